"""The evaluator on estimates: the truth reproduces the published rows, latency is compensated."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from companion.config import load_tracker_config, load_tuned_gains
from companion.evaluation.evaluate import evaluate
from companion.evaluation.runs import fly_variants, scenario_flight
from companion.evaluation.variants import Models, load_variants, variant_method
from companion.metrics import path_deviation
from companion.scenarios import load_scenarios
from sitl.estimate import parse_estimate

PUBLISHED = Path(__file__).resolve().parents[1] / "docs" / "results" / "eval.json"


def test_ideal_reproduces_the_published_rows_exactly() -> None:
    """`ideal` is the first version's evaluator, to rounding, for rows whose method did not
    change (best and the rule correct z on the roll-bias scenarios since, F1* is not one; best
    corrects its forecasts by the model's measured bias on PD since 2026-12-17, and filters the
    velocity it is handed since that night: ideal F1* px4 1.602 -> 1.613 cm). The rule is held;
    `paper`'s relearns amplify the last digits another numba moves (docs/results/estimates.md)."""
    published = {(r["scenario"], r["fc"], r["variant"]): r
                 for r in json.loads(PUBLISHED.read_text())["rows"]}
    rows, _ = evaluate(scenarios=["F1*-slalom"], fcs=["px4"], variants=["baseline", "no_predictor"],
                       runs=8, workers=1, progress=False, estimates=["ideal"])
    # bit for bit where the rows were made; another release of numba's LLVM or numpy's BLAS
    # moves the last digits (seen on 2026-12-17: 22.741562019829093 -> ...911 for the baseline,
    # a relative 1e-15), so the figures are held to 1e-9 relative, far below any method change
    for r in rows:
        old = published[(r.scenario, r.fc, r.variant)]
        assert r.relearns == old["relearns"]
        assert r.avg_dev_cm == pytest.approx(old["avg_dev_cm"], rel=1e-9, abs=0.0)
        assert r.max_dev_cm == pytest.approx(old["max_dev_cm"], rel=1e-9, abs=0.0)
        assert r.estimate == "ideal"
        assert r.estimate_floor_cm == 0.0


def _best(estimate: str, latency: str) -> float:
    cfg = load_tracker_config()
    variants, tuned = load_variants(), load_tuned_gains()
    method = variant_method(variants["best"], cfg, "pd", tuned=tuned)
    method = method.model_copy(update={"latency": latency})
    flight = scenario_flight(load_scenarios(None, names=["F2*-slalom"])[0])
    runs = fly_variants(flight, "pd", [(variants["best"], method)], cfg=cfg, models=Models(),
                        runs=1, estimate=parse_estimate(estimate))
    return 100 * float(path_deviation(flight.trajectory, runs[0].p).mean())


def test_latency_compensation_keeps_best_on_the_path() -> None:
    """One 50 ms step of estimate delay: uncompensated, best's samples pair each state with the
    wrong setpoint (measured 4.8 cm against the rule's 3.1); compensated, about 1.1 cm."""
    late = _best("mocap@50ms", "ignore")
    compensated = _best("mocap@50ms", "compensate")
    fresh = _best("mocap", "compensate")
    assert compensated < 0.5 * late
    assert compensated < 2.0 * fresh + 0.5
    assert fresh == pytest.approx(_best("mocap", "ignore"))  # nothing to compensate: the same


def test_an_origin_offset_starts_the_vehicle_at_the_flight_start_in_its_own_frame() -> None:
    """Under px4-sih (the first fix off by decimetres) the evaluator's vehicle starts where its
    flight starts in its local frame, as a live flight does once it has flown there: the truth
    scored at step 0 is the perturbed start itself. Before, it started at the true start, a
    jump of the origin offset (up to 57 cm) off the path that the first seconds closed, the
    same for every method (a 56.81 cm max in every row of one evaluation)."""
    scenario = load_scenarios(None, names=["F1*-slalom"])[0]
    cfg = load_tracker_config()
    variant = load_variants()["baseline"]
    estimate = parse_estimate("px4-sih")
    flight = scenario_flight(scenario)
    runs = fly_variants(flight, "px4", [(variant, variant_method(variant, cfg, "px4"))], cfg=cfg,
                        models=Models(), runs=3, estimate=estimate)
    origins = [estimate.origin(i) for i in range(3)]  # fly_variants' estimate seeds, seed 0
    assert max(float(np.linalg.norm(o)) for o in origins) > 0.2  # the case is there
    start = flight.trajectory.position(0.0)
    for run in runs:
        assert np.linalg.norm(run.p[0] - start) < 0.005  # the 1 mm perturbation, not the origin
