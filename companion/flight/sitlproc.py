"""The bundled SITL (`sitl run`) as a subprocess: started, waited for, stopped, its pace read.

Used by the demo, the fleet and the flight benchmarks; the tests have their own helper that
also checks exit codes (tests/support.py).
"""

from __future__ import annotations

import re
import signal
import subprocess
import sys
import threading
from collections.abc import Sequence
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
    lines: list[str] = field(default_factory=list)

    @classmethod
    def start(cls, *, instance: int, speed: float = 1.0, fc: str = "px4",
              faults: Sequence[Fault] = (), scenario: Path | None = None,
              wait: bool = True) -> SitlProcess:
        cmd = [sys.executable, "-m", "sitl", "run", "--instance", str(instance), "--speed",
               f"{speed:g}", "--fc", fc, "--log-level", "WARNING"]
        if scenario is not None:
            cmd += ["--scenario", str(scenario)]
        for f in faults:
            cmd += ["--fault", fault_spec(f)]
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        s = cls(proc, instance)
        threading.Thread(target=s._pump, daemon=True).start()
        if wait:
            s.wait_ready()
        return s

    def _pump(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line.rstrip())
        self._ready.set()

    def __post_init__(self) -> None:
        self._ready = threading.Event()

    def wait_ready(self, timeout_s: float = 120.0) -> None:
        def ready() -> bool:
            return any(READY in line for line in self.lines)

        for _ in range(int(timeout_s / 0.05)):
            if ready() or self.proc.poll() is not None:
                break
            self._ready.wait(0.05)
        if not ready():
            self.proc.kill()
            raise FlightError(f"SITL instance {self.instance} did not start:\n"
                              + "\n".join(self.lines[-20:]))

    def stop(self, timeout_s: float = 15.0) -> Pace | None:
        """SIGTERM, wait, and the pace it reported on the way out (None: it did not say)."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._ready.wait(5.0)  # the pump has read everything once stdout closes
        for line in self.lines:
            if m := _PACE.search(line):
                return Pace(float(m[1]), float(m[2]), float(m[3]), float(m[4]), int(m[5]),
                            float(m[6]))
        return None
