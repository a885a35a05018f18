"""How many SITL+companion pairs this machine flies at once in real time at 20 Hz.

Fleets of growing size fly the paper's slalom under F1* (method best, the PX4-like controller,
SITL at 1x), every pair its own two processes. A fleet is sustained when every companion
completes with setpoint period jitter p99 <= 5 ms and every SITL kept the wall clock (pace
>= 0.99 of real time, no clock resync). A mission is 200 setpoint periods, so its p99 is its
second-worst period: one stall of the shared machine (seen: 60-80 ms, the SITLs' clocks
stalling with the companions) decides it. Each size gets up to three attempts, like the other
benches' best of a few repeats, and every attempt is printed; the bench stops at the first size
that no attempt sustains.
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
ATTEMPTS = 3
FIRST_INSTANCE = 31  # away from the tests' and the other benches' instances


def attempt(n: int) -> tuple[bool, dict[str, float]]:
    with tempfile.TemporaryDirectory() as tmp:
        cfg = FleetConfig(n=n, mission=ROOT / "missions" / "paper-slalom.yaml",
                          faults=((ThrustLoss.paper(2, 0.7),),), method="best",
                          first_instance=FIRST_INSTANCE, out=Path(tmp))
        load = os.getloadavg()[0]
        start = time.monotonic()
        results = fly_fleet(cfg, progress=lambda _: None)
        wall = time.monotonic() - start
    ok = all(r.ok for r in results)
    fig = {"completed": float(sum(r.ok for r in results)),
           "jitter_ms_p99_max": max(r.jitter_ms_p99 for r in results) if ok else float("nan"),
           "jitter_ms_p50_max": max(r.jitter_ms_p50 for r in results) if ok else float("nan"),
           "sitl_pace_min": min(r.sitl_factor for r in results),
           "sitl_lag_ms_max": max(r.sitl_max_lag_ms for r in results),
           "sitl_resyncs": float(sum(r.sitl_resyncs for r in results)),
           "cpu_per_pair": statistics.median(r.companion_cpu + r.sitl_cpu for r in results),
           "avg_dev_cm_median": statistics.median(r.avg_dev_cm for r in results) if ok
           else float("nan")}
    good = (ok and fig["jitter_ms_p99_max"] <= JITTER_P99_MS and fig["sitl_pace_min"] >= 0.99
            and fig["sitl_resyncs"] == 0)
    for r in results:
        if r.error:
            print(f"      {r.vehicle}: {r.error.splitlines()[-1]}")
    print(f"  {n:2d} pairs: {fig['completed']:.0f}/{n} completed, jitter p99 worst "
          f"{fig['jitter_ms_p99_max']:6.2f} ms (p50 worst {fig['jitter_ms_p50_max']:.2f}), SITL "
          f"pace >= {fig['sitl_pace_min']:.3f}, lag <= {fig['sitl_lag_ms_max']:6.1f} ms, "
          f"{fig['sitl_resyncs']:.0f} resyncs, CPU per pair {100 * fig['cpu_per_pair']:.0f} %, "
          f"avg dev median {fig['avg_dev_cm_median']:5.2f} cm, "
          f"{wall:.0f} s (load before {load:.2f}): {'sustained' if good else 'NOT sustained'}",
          flush=True)
    return good, fig


def run(quick: bool = False) -> dict[str, float]:
    sizes = [1, 2] if quick else [1, 2, 4, 6, 7, 8, 10, 12, 14, 16]
    out: dict[str, float] = {}
    sustained = 0
    for n in sizes:
        good = False
        for k in range(ATTEMPTS):
            good, fig = attempt(n)
            out |= {f"n{n}_try{k + 1}_{key}": v for key, v in fig.items()}
            if good:
                break
        if not good:
            break
        sustained = n
    out["pairs_sustained"] = float(sustained)
    print(f"  pairs sustained in real time at 20 Hz with jitter p99 <= {JITTER_P99_MS:g} ms: "
          f"{sustained} (sizes tried: {sizes}, up to {ATTEMPTS} attempts each)")
    return out
