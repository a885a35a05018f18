"""Test support: a real `sitl run` subprocess on loopback, started and stopped by the test."""

from __future__ import annotations

import itertools
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field

# Instances 1..9 rotate so that consecutive tests never reuse a port still held by a slow stop.
_instances = itertools.cycle(range(1, 10))
READY_LINE = "offboard link listening"


@dataclass
class SitlProcess:
    proc: subprocess.Popen[str]
    instance: int
    speed: float
    output: list[str] = field(default_factory=list)

    @property
    def system_id(self) -> int:
        return self.instance + 1

    @property
    def mavsdk_url(self) -> str:
        return f"udpin://0.0.0.0:{14540 + self.instance}"

    @property
    def offboard_port(self) -> int:
        """Where a client writes to reach the offboard link (PX4: 14580 + i)."""
        return 14580 + self.instance

    @property
    def gcs_port(self) -> int:
        return 18570 + self.instance

    def stop(self, sig: int = signal.SIGTERM, timeout: float = 15.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            return self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
            raise


def _pump(proc: subprocess.Popen[str], sink: list[str], ready: threading.Event) -> None:
    assert proc.stdout is not None
    for line in proc.stdout:
        sink.append(line.rstrip("\n"))
        if READY_LINE in line:
            ready.set()
    ready.set()


@contextmanager
def sitl_process(*args: str, speed: float = 1.0, instance: int | None = None,
                 ready_timeout: float = 120.0, extra_env: dict[str, str] | None = None,
                 check_exit: bool = True) -> Iterator[SitlProcess]:
    """Start `python -m sitl run` and wait until it listens; SIGTERM it afterwards (exit 0)."""
    i = next(_instances) if instance is None else instance
    cmd: Sequence[str] = [sys.executable, "-m", "sitl", "run", "--instance", str(i),
                          "--speed", str(speed), "--log-level", "WARNING", *args]
    env = {**os.environ, **(extra_env or {})}
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env=env)
    sp = SitlProcess(proc, i, speed)
    ready = threading.Event()
    threading.Thread(target=_pump, args=(proc, sp.output, ready), daemon=True).start()
    if not ready.wait(ready_timeout) or proc.poll() is not None:
        sp.stop(signal.SIGKILL)
        raise RuntimeError("sitl did not start:\n" + "\n".join(sp.output))
    try:
        yield sp
    finally:
        code = sp.stop()
        time.sleep(0.05)
        if check_exit:  # a test that kills the SITL on purpose says so
            assert code == 0, f"sitl exited with {code}:\n" + "\n".join(sp.output[-30:])
