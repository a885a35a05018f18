"""The gains a method flies under an estimate profile: one lookup for the evaluator, the sweep
and `companion fly --estimate` (companion/config.py tuned_key)."""

from __future__ import annotations

from pathlib import Path

from companion.config import Gains, load_tuned_gains, tuned_key
from companion.evaluation.px4compare import Autopilot
from companion.flight.fly import FlightConfig, prepare
from companion.mission import load_mission
from companion.modes import fly_estimates

ROOT = Path(__file__).resolve().parents[1]


def test_the_most_specific_tuned_key_wins_and_the_truths_is_the_fallback() -> None:
    g = Gains(kp=1.0, ki=0.1, kd=0.0)
    table = {"px4": {"best": g, "best@vision": g, "best@vision@50ms": g}}
    assert tuned_key(table, "px4", "best", "vision@50ms") == "best@vision@50ms"
    assert tuned_key(table, "px4", "best", "vision@20ms") == "best@vision"  # nearer 0 than 50
    assert tuned_key(table, "px4", "best", "vision@25ms") == "best@vision"  # a tie: the shorter
    assert tuned_key(table, "px4", "best", "vision@40ms") == "best@vision@50ms"
    assert tuned_key(table, "px4", "best", "vision@80ms") == "best@vision@50ms"
    assert tuned_key(table, "px4", "best", "mocap@40ms") == "best"  # not tuned under mocap
    only_late = {"px4": {"best": g, "best@vision@50ms": g}}
    assert tuned_key(only_late, "px4", "best", "vision") == "best@vision@50ms"
    assert tuned_key(table, "px4", "best", "vision") == "best@vision"
    assert tuned_key(table, "px4", "best", "gnss") == "best"  # not tuned under gnss
    assert tuned_key(table, "px4", "best", "ideal") == "best"
    assert tuned_key(table, "pd", "best", "vision") == "best"  # nothing for pd


def test_fly_flies_the_gains_tuned_under_its_estimate() -> None:
    table = load_tuned_gains()
    # the shipped table has best tuned under vision on px4 (RTK-grade PX4 flies it) and under
    # px4-sih, and nothing under gnss: there the truth's gains fly
    assert tuned_key(table, "px4", "best", "vision") == "best@vision"
    assert tuned_key(table, "px4", "best", "px4-sih") == "best@px4-sih"
    assert tuned_key(table, "px4", "best", "gnss") == "best"
    # somewhere the tuned gains differ by estimate, or this test could not tell them apart
    assert any(table[fc][f"{v}@vision"] != table[fc][v] for fc in ("pd", "px4")
               for v in ("best", "no_predictor"))
    mission = load_mission(ROOT / "missions" / "paper-slalom.yaml")
    for fc in ("pd", "px4"):
        for estimate in fly_estimates():
            for method, variant in (("best", "best"), ("rule", "no_predictor")):
                tracker, _ = prepare(FlightConfig(url="udpin://0.0.0.0:14540", mission=mission,
                                                  method=method, estimate=estimate,
                                                  fc_profile=fc))
                key = tuned_key(table, fc, variant, estimate)
                assert tracker.method.gains == table[fc][key], (fc, method, estimate)


def test_px4_compare_tells_the_companion_what_each_autopilot_estimates(tmp_path: Path) -> None:
    def told(kind: str, *sitl_args: str) -> str:
        return Autopilot(kind, tmp_path, 0, None, sitl_args).estimate

    assert told("px4-rtk") == "vision"  # EKF2 on RTK-grade GNSS
    assert told("px4-stock") == "gnss"
    assert told("sitl") == "ideal"
    assert told("sitl", "--estimate", "vision") == "vision"  # the live check's SITL
    assert told("sitl", "--estimate", "mocap@50ms") == "mocap"
    assert told("sitl", "--estimate", "my-profile.yaml") == "ideal"  # no gains tuned for it
    # PX4 SIH's EKF2 as measured, standing in for px4-rtk: px4-rtk's gains
    assert told("sitl", "--estimate", "px4-sih") == told("px4-rtk")


def test_px4_compare_draws_another_estimate_for_each_run(tmp_path: Path) -> None:
    """Run r of every cell boots our SITL on estimate seed r: the methods of a run fly the same
    errors and the runs different ones (one draw for all made one draw's luck the check's)."""
    ap = Autopilot("sitl", tmp_path, 6, None, ("--estimate", "vision"))
    assert ap.sitl_args_for(0) == ["--estimate", "vision", "--estimate-seed", "0"]
    assert ap.sitl_args_for(2)[-2:] == ["--estimate-seed", "2"]
    held = Autopilot("sitl", tmp_path, 6, None, ("--estimate", "vision", "--estimate-seed", "9"))
    assert held.sitl_args_for(2) == ["--estimate", "vision", "--estimate-seed", "9"]
