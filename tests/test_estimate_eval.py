"""The evaluator on estimates: the truth reproduces the published rows, latency is compensated."""

from __future__ import annotations

import json
from pathlib import Path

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
