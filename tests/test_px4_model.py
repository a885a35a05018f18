"""The px4 profile's shipped model against the simulator itself, on the inputs best makes.

The look-ahead law integrates the error its model forecasts with the correction held. Its
inputs come from its own corrections: each step of c enters the velocity setpoint as a kick of
(c(k+1) - c(k)) / dt, up to 1 m/s, which no training reference holds. The 40-40 network the px4
profile shipped before extrapolated the vehicle's lateral velocity there (its forecast 1.4 s
times that velocity beyond the simulator's, 12 cm sd), and the correction limit-cycled at 2 Hz.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from companion.config import load_tracker_config, load_tuned_gains
from companion.evaluation.oracle import OraclePredictor
from companion.evaluation.runs import fly_variants, scenario_flight
from companion.evaluation.variants import Models, build_tracker, load_variants, variant_method
from companion.learning.config import default_path, load_learning_config
from companion.learning.shipped import shipped_models
from companion.metrics import path_deviation
from companion.scenarios import load_scenarios
from companion.tracker.predictor import Now
from companion.tracker.tracker import Tracker
from mtcommon.yamlio import ParamsError

SHIFT_M = 0.01  # a held lateral shift of the setpoint, to measure the forecast's answer to it


def test_the_px4_model_forecasts_what_the_simulator_does_under_best_s_corrections(
        monkeypatch: Any) -> None:
    """bias-0.05 on px4, true state: at every step the law's own question (where will the
    vehicle be 0.4-0.8 s ahead with the correction held) through the adapted model and through a
    clone of the simulator. Measured with the linear model: the two differ by 0.3 cm (sd), the
    answer to a held 1 cm shift 0.11 against the simulator's 0.16, the correction's step 0.07
    cm rms across the line, best 0.43 cm against the rule's 0.86. The network shipped before:
    12.4 cm, 0.05, 4.2 cm and 0.79 cm."""
    records: list[tuple[float, float, float]] = []
    lookahead = Tracker._lookahead

    def with_oracle(*args: Any, engine: Any, row: int, substeps: int, **kw: Any) -> Tracker:
        tracker = build_tracker(*args, engine=engine, row=row, substeps=substeps, **kw)
        tracker.oracle = OraclePredictor(engine, row, substeps)  # type: ignore[attr-defined]
        return tracker

    def asked(self: Tracker, now: Now, t_next: float, rule: Any, since: Any) -> Any:
        la = self.method.lookahead
        assert la is not None
        assert self.predictor is not None
        h = la.horizon
        p_d, v_d, a_d = self.trajectory.sample(t_next + self.dt * np.arange(h))
        sp = p_d + self._c
        shifted = sp + np.array([0.0, SHIFT_M, 0.0])  # the line runs north: east is across
        args = (np.stack([sp, shifted]), np.stack([v_d, v_d]), np.stack([a_d, a_d]))
        model = self.predictor.rollout(now, *args)[:, h // 2:, 1].mean(axis=1)
        truth = self.oracle.rollout(now, *args)[:, h // 2:, 1].mean(axis=1)  # type: ignore[attr-defined]
        records.append((model[0] - truth[0], (model[1] - model[0]) / SHIFT_M,
                        (truth[1] - truth[0]) / SHIFT_M))
        return lookahead(self, now, t_next, rule, since)

    monkeypatch.setattr("companion.evaluation.runs.build_tracker", with_oracle)
    monkeypatch.setattr(Tracker, "_lookahead", asked)
    cfg, variants, tuned = load_tracker_config(), load_variants(), load_tuned_gains()
    flight = scenario_flight(load_scenarios(None, names=["bias-0.05"])[0])
    chosen = [(variants[n], variant_method(variants[n], cfg, "px4", tuned=tuned))
              for n in ("no_predictor", "best")]
    flown = {r.variant: r for r in fly_variants(flight, "px4", chosen, cfg=cfg, models=Models(),
                                                runs=1)}
    miss, model_gain, true_gain = np.array(records[20:]).T  # past the first adaptation
    assert len(miss) > 100
    assert np.std(miss) < 0.02  # m: the network's was 0.124
    assert 0.5 < np.mean(model_gain) / np.mean(true_gain) < 1.5  # the network's 0.29
    step_across = np.sqrt(np.mean(np.diff(flown["best"].c[40:, 1]) ** 2))
    assert step_across < 0.01  # m a step: the network's cycle ran at 0.042
    dev = {v: float(path_deviation(flight.trajectory, r.p).mean()) for v, r in flown.items()}
    assert dev["best"] < 0.7 * dev["no_predictor"]  # the network's 0.79 against 0.86 cm


def test_a_linear_model_ships_for_px4() -> None:
    """models.yaml asks broad-state-px4 for no hidden layer, and its artifact has none."""
    entry = next(m for m in shipped_models() if m.name == "broad-state-px4")
    assert entry.hidden == ()
    model = Models().get("broad-state-px4")
    assert len(model.net.weights) == 1  # inputs straight to outputs
    assert model.net.sizes == (model.features.n_in, model.features.n_out)


@pytest.mark.parametrize(("hidden", "message"), [
    ("[0]", "expected a list of layer widths"), ("[true]", "expected a list of layer widths"),
    ("40", "expected a list of layer widths"), ("[1, 1, 1, 1, 1, 1, 1, 1, 1]", "9 hidden layers"),
])
def test_hidden_widths_are_checked_where_they_are_given(tmp_path: Path, hidden: str,
                                                        message: str) -> None:
    text = default_path().read_text().replace("hidden: [40, 40]", f"hidden: {hidden}")
    bad = tmp_path / "learning.yaml"
    bad.write_text(text)
    with pytest.raises(ParamsError, match=rf"learning.yaml:3: network.hidden: {message}"):
        load_learning_config(bad)
    assert load_learning_config(default_path()).hidden == (40, 40)
    linear = tmp_path / "linear.yaml"
    linear.write_text(default_path().read_text().replace("hidden: [40, 40]", "hidden: []"))
    assert load_learning_config(linear).hidden == ()


def test_train_takes_its_hidden_widths_from_the_command_line(tmp_path: Path) -> None:
    """`--hidden none` is a linear model; a wrong width is refused by name before any data is
    read."""
    for bad, said in (("40,x", "expected widths like 40,40, or none"),
                      ("0", "expected a list of layer widths")):
        res = subprocess.run([sys.executable, "-m", "companion", "train", "--data",
                              str(tmp_path / "absent"), "--out", str(tmp_path / "m"),
                              "--hidden", bad], capture_output=True, text=True, timeout=120,
                             check=False)
        assert res.returncode == 2
        assert said in res.stderr
