"""best on a PX4 whose vertical velocity loop is faster than the one its model was trained on."""

from __future__ import annotations

import numpy as np
import pytest

from companion.config import load_tracker_config, load_tuned_gains
from companion.evaluation.evaluate import evaluate
from companion.evaluation.runs import fly_variants, scenario_flight
from companion.evaluation.variants import Models, load_variants, variant_method
from companion.metrics import path_deviation
from companion.scenarios import load_scenarios
from mtcommon.yamlio import ParamsError
from sitl.fcparams import load_fc, retuned


def _fly(method_update: dict[str, object] | None = None) -> dict[str, tuple[float, float]]:
    """bias-0.05 on the px4 profile with MPC_Z_VEL_P_ACC 6 (PX4's default 4, the models'; PX4
    allows 2-15): each variant's average deviation (cm) and the truth's vertical acceleration
    rms (m/s^2, from its velocity a setpoint step apart)."""
    cfg = load_tracker_config()
    variants, tuned = load_variants(), load_tuned_gains()
    faster = retuned(load_fc("px4"), {"velocity_p_z": 6.0})
    flight = scenario_flight(load_scenarios(None, names=["bias-0.05"])[0])
    chosen = []
    for name in ("no_predictor", "best"):
        method = variant_method(variants[name], cfg, "px4", tuned=tuned)
        if name == "best" and method_update:
            assert method.lookahead is not None
            method = method.model_copy(update={
                "lookahead": method.lookahead.model_copy(update=method_update)})
        chosen.append((variants[name], method))
    runs = fly_variants(flight, "px4", chosen, cfg=cfg, models=Models(), runs=1, autopilot=faster)
    return {r.variant: (100 * float(path_deviation(flight.trajectory, r.p).mean()),
                        float(np.sqrt(np.mean((np.diff(r.v[:, 2]) / cfg.dt) ** 2)))) for r in runs}


def test_a_faster_vertical_loop_than_the_models_does_not_limit_cycle() -> None:
    """The correction's step enters the velocity setpoint as its rate; a vertical loop 1.5 times
    as fast as the model's answered it strongly enough that the look-ahead chased its own
    answer (measured with the linear px4 model: the vehicle's vertical acceleration 5.2 m/s^2
    rms, best 1.34 cm against the rule's 0.86; with the 40-40 network shipped before, 4.9 m/s^2
    and 5.5 cm). With the vertical rate bounded as shipped (0.3 m/s, 1.5 cm a step) a smaller
    cycle remains (1.6 m/s^2; the rule 0.02) and best flies 0.50 cm, below the rule (the network:
    0.67); unbounded, the same flight cycles."""
    bounded = _fly()
    unbounded = _fly({"vertical_rate_max_m_s": None})
    dev, shake = bounded["best"]
    assert dev < 0.7 * bounded["no_predictor"][0]
    assert unbounded["best"][0] > bounded["no_predictor"][0]
    assert shake < 0.4 * unbounded["best"][1]


def test_a_wrong_fc_gain_is_refused_before_any_flight() -> None:
    with pytest.raises(ParamsError, match="unknown FC gain velocity_p_zz"):
        evaluate(scenarios=["bias-0.05"], fcs=["px4"], variants=["best"], runs=1, workers=1,
                 progress=False, fc_gains={"velocity_p_zz": 6.0})
    with pytest.raises(ParamsError, match="velocity_p_z: must not be negative, got nan"):
        evaluate(scenarios=["bias-0.05"], fcs=["px4"], variants=["best"], runs=1, workers=1,
                 progress=False, fc_gains={"velocity_p_z": float("nan")})
