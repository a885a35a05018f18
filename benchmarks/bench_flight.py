"""The flight process's timing against the bundled SITL over UDP loopback.

The SITL runs at 2.5x, so the 20 Hz method steps come every 20 ms of wall time: the loop runs
at 50 Hz while the paper's method relearns in its worker process (about 150 times a flight).
Figures: setpoint period jitter |period - 20 ms| (p50, p99), how late steps start, the time
from a telemetry sample's arrival to the setpoint handed to MAVSDK, and the companion
process's CPU share (all its threads, MAVSDK's included) over the mission.
Target: jitter p99 <= 2 ms at 50 Hz, including while relearning.
"""

from __future__ import annotations

import asyncio
import resource
import tempfile
import time
from pathlib import Path

import numpy as np

from companion.flight.flightlog import read_log
from companion.flight.fly import FlightConfig, FlightResult, fly
from companion.flight.sitlproc import SitlProcess
from companion.mission import load_mission

ROOT = Path(__file__).resolve().parents[1]
SPEED = 2.5
INSTANCE = 8


def cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def run(quick: bool = False) -> dict[str, float]:
    mission = load_mission(ROOT / "missions" / "paper-slalom.yaml")
    sitl = SitlProcess.start(instance=INSTANCE, speed=SPEED,
                             scenario=ROOT / "params" / "scenarios" / "f1star.yaml")
    out: dict[str, float] = {}
    print(f"flight over MAVLink, SITL at {SPEED:g}x: the 20 Hz method at 50 Hz of wall time")
    try:
        with tempfile.TemporaryDirectory() as logs:
            for method in ("paper", "best") if not quick else ("best",):
                cfg = FlightConfig(url=f"udpin://0.0.0.0:{14540 + INSTANCE}", mission=mission,
                                   method=method, log_dir=Path(logs), fault="F1star",
                                   time_scale=SPEED)
                wall, cpu = time.monotonic(), cpu_s()
                r: FlightResult = asyncio.run(fly(cfg, progress=lambda _s: None))
                wall, cpu = time.monotonic() - wall, cpu_s() - cpu
                _, c = read_log(r.log)
                worst = int(np.nanargmax(c["late_ms"]))
                out[f"{method}_worst_late_step"] = float(worst)
                period = np.diff(c["wall_s"]) * 1e3
                jitter = np.abs(period - 1e3 * 0.05 / SPEED)
                for key, value in (
                        ("jitter_ms_p50", np.percentile(jitter, 50)),
                        ("jitter_ms_p99", np.percentile(jitter, 99)),
                        ("late_ms_p99", np.nanpercentile(c["late_ms"], 99)),
                        ("latency_ms_p50", np.nanpercentile(c["latency_ms"], 50)),
                        ("latency_ms_p99", np.nanpercentile(c["latency_ms"], 99)),
                        ("step_ms_p99", np.nanpercentile(c["step_ms"], 99)),
                        ("cpu_share", cpu / wall), ("relearns", r.relearns)):
                    out[f"{method}_{key}"] = float(value)
                print(f"  {method:6} jitter p50 {out[f'{method}_jitter_ms_p50']:.2f} ms, p99 "
                      f"{out[f'{method}_jitter_ms_p99']:.2f} ms; late p99 "
                      f"{out[f'{method}_late_ms_p99']:.2f} ms; telemetry->setpoint p50 "
                      f"{out[f'{method}_latency_ms_p50']:.2f} ms, p99 "
                      f"{out[f'{method}_latency_ms_p99']:.2f} ms; step p99 "
                      f"{out[f'{method}_step_ms_p99']:.2f} ms; {r.relearns} relearns; CPU "
                      f"{100 * out[f'{method}_cpu_share']:.0f} % of a core (whole flight); "
                      f"latest step {worst} of {len(c['t'])}",
                      flush=True)
    finally:
        sitl.stop()
    return out
