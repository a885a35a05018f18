"""`companion demo`: the bundled SITL under a fault scenario (the paper's F1* unless told), the
paper's mission flown over real MAVLink uncorrected, with the paper's method, with the non-learned
rule and with best, the comparison and the figures. `rule` (the evaluator's no_predictor: the
paper's PID rule on the observed deviation, with its tuned gains) is the honest baseline a
learned method must beat.

The SITL runs as a subprocess at a speed factor (simulated seconds per wall second) and the
companion's clock runs at the same factor, so the demo takes about a minute.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Sequence
from pathlib import Path

from companion.faultnames import describe_all, first_onset_s, scenario_path
from companion.fleet import GCS_PORT, MAVSDK_BASE
from companion.flight.fly import METHODS as FLIGHT_METHODS
from companion.flight.fly import FlightConfig, FlightResult, fly
from companion.flight.report import LEGEND, write_comparison, write_report
from companion.flight.sitlproc import SitlProcess
from companion.mission import load_mission
from companion.modes import METHOD_CHOICES
from mtcommon.data import resolve
from sitl.faults import load_scenario

INSTANCE = 7  # away from the default 0, so that a real SITL on 14540 is not disturbed
SCENARIO = "f1star"
MISSION = "paper-slalom"  # a shipped mission (missions/), found by the data locator
METHODS = METHOD_CHOICES


def check_instance(instance: int) -> None:
    """A SITL instance the demo can use: PX4's numbering, its MAVSDK port not the GCS port."""
    if not 0 <= instance <= 253:
        raise ValueError(f"--instance {instance}: must lie in 0..253 (system id = instance + 1)")
    if MAVSDK_BASE + instance == GCS_PORT:
        raise ValueError(f"--instance {instance}: its MAVSDK port {GCS_PORT} is where every SITL "
                         "sends its ground-station link; take another")


def demo(out: Path, speed: float = 3.0, *, instance: int = INSTANCE,
         scenario: str | Path = SCENARIO, methods: Sequence[str] = METHODS,
         mission_name: str | Path = MISSION) -> list[FlightResult]:
    """Fly the paper's slalom (or `mission_name`: a shipped mission's name or a mission file)
    once per method on SITL `instance` under `scenario` (a short name from params/scenarios/ or
    a file); the table and the figures into `out`."""
    check_instance(instance)
    unknown = [m for m in methods if m not in FLIGHT_METHODS]
    if unknown or not methods:
        raise ValueError(f"--methods: unknown {', '.join(unknown) or '(none given)'} "
                         f"(known: {', '.join(FLIGHT_METHODS)})")
    scenario_file = scenario_path(scenario)
    faults = load_scenario(scenario_file)
    onset = first_onset_s(faults)
    words = describe_all(faults) + (" after the SITL started" if onset else "")
    mission = load_mission(resolve("missions", mission_name))
    label = scenario_file.stem
    # the onset is on the SITL's clock (simulated s since it started), which the log places
    # against the mission's through the autopilot's time stamps (autopilot_t0_s)
    meta: tuple[tuple[str, str], ...] = (("fault_description", words), ("scenario", label))
    if onset is not None:
        meta += (("fault_onset_s", f"{onset:g}"),)
    print(f"companion demo: starting the bundled SITL instance {instance} (PX4-like controller; "
          f"{words}) at {speed:g}x", flush=True)
    sitl = SitlProcess.start(instance=instance, speed=speed, scenario=scenario_file)
    results = []
    started = time.monotonic()
    try:
        for i, method in enumerate(methods):
            print(f"[{i + 1}/{len(methods)}] flying {mission.name} with method {method}", flush=True)
            cfg = FlightConfig(url=sitl.mavsdk_url, mission=mission, method=method,
                               fc_profile="px4", log_dir=out / "logs", vehicle="hummingbird",
                               fault=label, time_scale=speed, log_meta=meta)
            results.append(asyncio.run(fly(cfg, progress=lambda s: print(f"      {s}", flush=True))))
    finally:
        sitl.stop()
    print(f"\ncompanion demo: {mission.name} under {words} on the PX4-like SITL, over MAVLink "
          f"({time.monotonic() - started:.0f} s)")
    print(format_table(results))
    for r in results:
        print(f"figure: {write_report(r.log, out / (r.log.stem + '.png'))}")
    both = write_comparison([r.log for r in results],
                            out / f"{mission.name}_{label}_comparison.png")
    print(f"figure: {both}")
    return results


def format_table(results: Sequence[FlightResult]) -> str:
    lines = [f"{'method':<8} {'avg dev cm':>10} {'max dev cm':>10} {'track cm':>9} "
             f"{'relearns':>8} {'jitter p99 ms':>13}"]
    lines += [f"{r.method:<8} {r.avg_dev_cm:10.2f} {r.max_dev_cm:10.2f} {r.track_err_cm:9.2f} "
              f"{r.relearns:8d} {r.period_jitter_ms_p99:13.2f}" for r in results]
    return "\n".join([*lines, *(f"  {line}" for line in LEGEND)])
