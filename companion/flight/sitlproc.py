"""The bundled SITL (`sitl run`) as a subprocess: started, waited for, stopped, its pace read.

Used by the demo, the fleet, the flight benchmarks and the tests (tests/support.py).
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from companion.flight.fly import FlightError
from sitl.faults import Fault, fault_spec

READY = "offboard link listening"
_PACE = re.compile(r"sitl: stopped: ([\d.]+) s simulated in ([\d.]+) s of wall time \(([\d.]+)x\), "
                   r"lag behind the wall clock at most (-?[\d.]+) ms, (\d+) clock resyncs, "
                   r"([\d.]+) s of CPU")


@dataclass(frozen=True)
class Pace:
    """How well a SITL kept to the wall clock over its run."""

    simulated_s: float
    wall_s: float
    factor: float  # simulated / wall seconds (its --speed when it kept up)
    max_lag_ms: float  # the furthest it fell behind its schedule
    resyncs: int  # times it fell 0.5 s behind and gave up catching up
    cpu_s: float  # CPU seconds over its run (serving, start-up excluded)

    @property
    def cpu_share(self) -> float:
        return self.cpu_s / self.wall_s if self.wall_s > 0 else 0.0


@dataclass
class SitlProcess:
    proc: subprocess.Popen[str]
    instance: int
    speed: float = 1.0
    output: list[str] = field(default_factory=list)  # its stdout and stderr, line by line
    mavsdk_port: int | None = None  # where it sends offboard traffic (None: PX4's 14540 + i)

    @classmethod
    def start(cls, *, instance: int, speed: float = 1.0, fc: str | None = "px4",
              faults: Sequence[Fault] = (), scenario: Path | None = None,
              args: Sequence[str] = (), env: Mapping[str, str] | None = None,
              wait: bool = True, mavsdk_port: int | None = None) -> SitlProcess:
        """`sitl run --instance instance --speed speed` plus the faults and any other `args`.
        `mavsdk_port`: send the offboard link there instead of 14540 + instance (PX4's scheme
        gives instance 40 + i the MAVSDK port of instance i's offboard link)."""
        cmd = [sys.executable, "-m", "sitl", "run", "--instance", str(instance), "--speed",
               f"{speed:g}", "--log-level", "WARNING"]
        if fc is not None:
            cmd += ["--fc", fc]
        if scenario is not None:
            cmd += ["--scenario", str(scenario)]
        for f in faults:
            cmd += ["--fault", fault_spec(f)]
        if mavsdk_port is not None:
            cmd += ["--offboard-remote", f"127.0.0.1:{mavsdk_port}"]
        cmd += list(args)
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                env={**os.environ, **(env or {})})
        s = cls(proc, instance, speed, mavsdk_port=mavsdk_port)
        threading.Thread(target=s._pump, daemon=True).start()
        if wait:
            s.wait_ready()
        return s

    def __post_init__(self) -> None:
        self._eof = threading.Event()

    def _pump(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.output.append(line.rstrip("\n"))
        self._eof.set()

    @property
    def system_id(self) -> int:
        return self.instance + 1

    @property
    def mavsdk_url(self) -> str:
        """Where its companion listens (PX4 SITL: it sends offboard traffic to 14540 + i)."""
        return f"udpin://0.0.0.0:{self.mavsdk_port or 14540 + self.instance}"

    @property
    def offboard_port(self) -> int:
        """Where a client writes to reach the offboard link (PX4: 14580 + i)."""
        return 14580 + self.instance

    @property
    def gcs_port(self) -> int:
        return 18570 + self.instance

    def wait_ready(self, timeout_s: float = 120.0) -> None:
        def ready() -> bool:
            return any(READY in line for line in self.output)

        for _ in range(int(timeout_s / 0.05)):
            if ready() or self.proc.poll() is not None:
                break
            self._eof.wait(0.05)
        if not ready():
            self.terminate(signal.SIGKILL)
            raise FlightError(f"SITL instance {self.instance} did not start:\n"
                              + "\n".join(self.output[-20:]))

    def terminate(self, sig: int = signal.SIGTERM, timeout_s: float = 15.0) -> int:
        """Send `sig` (if still running) and wait: its exit code. Killed if it does not end."""
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            return self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
            raise
        finally:
            self._eof.wait(5.0)  # the pump has read everything once stdout closes

    def stop(self, timeout_s: float = 15.0) -> Pace | None:
        """SIGTERM, wait, and the pace it reported on the way out (None: it did not say)."""
        try:
            self.terminate(signal.SIGTERM, timeout_s)
        except subprocess.TimeoutExpired:
            return None
        for line in self.output:
            if m := _PACE.search(line):
                return Pace(float(m[1]), float(m[2]), float(m[3]), float(m[4]), int(m[5]),
                            float(m[6]))
        return None
