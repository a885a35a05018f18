"""How many SITL+companion pairs this machine flies at once in real time at 20 Hz.

Fleets of growing size fly the paper's slalom under F1* (method best, the PX4-like controller,
SITL at 1x), every pair its own two processes. A fleet is sustained when every companion
completes with setpoint period jitter p99 <= 5 ms and every SITL kept the wall clock (pace
>= 0.99 of real time, no clock resync). The bench stops at the first fleet that is not.
"""

from __future__ import annotations

import os
import statistics
import tempfile
import time
from pathlib import Path

from companion.fleet import FleetConfig, fly_fleet
from sitl.faults import ThrustLoss

ROOT = Path(__file__).resolve().parents[1]
JITTER_P99_MS = 5.0
FIRST_INSTANCE = 31  # away from the tests' and the other benches' instances


def run(quick: bool = False) -> dict[str, float]:
    sizes = [1, 2] if quick else [1, 2, 4, 6, 7, 8, 10, 12, 14, 16]
    out: dict[str, float] = {}
    sustained = 0
    for n in sizes:
        with tempfile.TemporaryDirectory() as tmp:
            cfg = FleetConfig(n=n, mission=ROOT / "missions" / "paper-slalom.yaml",
                              faults=((ThrustLoss.paper(2, 0.7),),), method="best",
                              first_instance=FIRST_INSTANCE, out=Path(tmp))
            load = os.getloadavg()[0]
            start = time.monotonic()
            results = fly_fleet(cfg, progress=lambda _: None)
            wall = time.monotonic() - start
        ok = all(r.ok for r in results)
        jitter = max(r.jitter_ms_p99 for r in results) if ok else float("nan")
        pace = min(r.sitl_factor for r in results)
        lag = max(r.sitl_max_lag_ms for r in results)
        resyncs = sum(r.sitl_resyncs for r in results)
        avg = statistics.median(r.avg_dev_cm for r in results) if ok else float("nan")
        good = ok and jitter <= JITTER_P99_MS and pace >= 0.99 and resyncs == 0
        out |= {f"n{n}_jitter_ms_p99_max": jitter, f"n{n}_sitl_pace_min": pace,
                f"n{n}_sitl_lag_ms_max": lag, f"n{n}_avg_dev_cm_median": avg,
                f"n{n}_completed": float(sum(r.ok for r in results))}
        print(f"  {n:2d} pairs: {sum(r.ok for r in results)}/{n} completed, jitter p99 worst "
              f"{jitter:6.2f} ms (p50 worst {max(r.jitter_ms_p50 for r in results):.2f}), SITL "
              f"pace >= {pace:.3f}, lag <= {lag:6.1f} ms, {resyncs} resyncs, avg dev median "
              f"{avg:5.2f} cm, {wall:.0f} s (load before {load:.2f}): "
              f"{'sustained' if good else 'NOT sustained'}", flush=True)
        if not good:
            break
        sustained = n
    out["pairs_sustained"] = float(sustained)
    print(f"  pairs sustained in real time at 20 Hz with jitter p99 <= {JITTER_P99_MS:g} ms: "
          f"{sustained} (of the sizes tried: {sizes})")
    return out
