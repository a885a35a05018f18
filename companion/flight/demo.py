"""`companion demo`: the bundled SITL with the paper's F1* fault, the paper's mission flown four
times over real MAVLink (uncorrected, the paper's method, the non-learned rule, best), the
comparison and the figures. `rule` (the evaluator's no_predictor: the paper's PID rule on the
observed deviation, with its tuned gains) is the honest baseline a learned method must beat.

The SITL runs as a subprocess at a speed factor (simulated seconds per wall second) and the
companion's clock runs at the same factor, so the demo takes about a minute.
"""

from __future__ import annotations

import asyncio
import time
from pathlib import Path

from companion.flight.fly import FlightConfig, FlightResult, fly
from companion.flight.report import write_report
from companion.flight.sitlproc import SitlProcess
from companion.mission import load_mission

ROOT = Path(__file__).resolve().parents[2]
INSTANCE = 7  # away from the default 0, so that a real SITL on 14540 is not disturbed
METHODS = ("none", "paper", "rule", "best")


def demo(out: Path, speed: float = 3.0) -> list[FlightResult]:
    mission = load_mission(ROOT / "missions" / "paper-slalom.yaml")
    scenario = ROOT / "params" / "scenarios" / "f1star.yaml"
    print(f"companion demo: starting the bundled SITL (PX4-like controller, fault F1*: 70% thrust "
          f"on the paper's propeller 2) at {speed:g}x", flush=True)
    sitl = SitlProcess.start(instance=INSTANCE, speed=speed, scenario=scenario)
    results = []
    started = time.monotonic()
    try:
        for i, method in enumerate(METHODS):
            print(f"[{i + 1}/{len(METHODS)}] flying {mission.name} with method {method}", flush=True)
            cfg = FlightConfig(url=f"udpin://0.0.0.0:{14540 + INSTANCE}", mission=mission,
                               method=method, fc_profile="px4", log_dir=out / "logs",
                               vehicle="hummingbird", fault="F1star", time_scale=speed)
            results.append(asyncio.run(fly(cfg, progress=lambda s: print(f"      {s}", flush=True))))
    finally:
        sitl.stop()
    print(f"\ncompanion demo: {mission.name} under F1* on the PX4-like SITL, over MAVLink "
          f"({time.monotonic() - started:.0f} s)")
    print(f"{'method':<8} {'avg dev cm':>10} {'max dev cm':>10} {'track cm':>9} {'relearns':>8} "
          f"{'jitter p99 ms':>13}")
    for r in results:
        print(f"{r.method:<8} {r.avg_dev_cm:10.2f} {r.max_dev_cm:10.2f} {r.track_err_cm:9.2f} "
              f"{r.relearns:8d} {r.period_jitter_ms_p99:13.2f}")
    for r in results:
        fig = write_report(r.log, out / (r.log.stem + ".png"))
        print(f"figure: {fig}")
    return results


