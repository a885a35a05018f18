"""Model artifacts round-trip, and a corrupt or mismatched one is refused with the reason."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from companion.learning.features import feature_set
from companion.learning.model import Adaptation, Model, ModelError, load_model
from companion.learning.network import Network


def _model(name: str = "paper") -> Model:
    fs = feature_set(name)
    net = Network.init((fs.n_in, 40, 40, fs.n_out), "relu", np.random.default_rng(0))
    return Model(fs, net, np.zeros(fs.n_in), np.ones(fs.n_in), np.zeros(fs.n_out),
                 np.full(fs.n_out, 0.01), dt=0.05, adaptation=Adaptation("gradient", 0.01, 10, 1.0),
                 meta={"training": {"dataset": "test"}})


def test_round_trip_keeps_every_weight_and_setting(tmp_path: Path) -> None:
    m = _model("state")
    m.save(tmp_path / "m")
    back = load_model(tmp_path / "m", feature_set_name="state", dt=0.05)
    x = np.random.default_rng(1).normal(size=(7, m.features.n_in))
    assert np.array_equal(back.predict(x), m.predict(x))
    assert back.adaptation == m.adaptation
    assert back.meta["training"]["dataset"] == "test"
    size = sum(f.stat().st_size for f in (tmp_path / "m").iterdir())
    assert size < 64_000  # a few tens of KB at most


def _edit_json(key: str, value: object) -> Callable[[Path], None]:
    def edit(d: Path) -> None:
        meta = json.loads((d / "model.json").read_text())
        meta[key] = value
        (d / "model.json").write_text(json.dumps(meta))
    return edit


def _edit_weights(change: Callable[[dict[str, np.ndarray]], None]) -> Callable[[Path], None]:
    def edit(d: Path) -> None:
        with np.load(d / "weights.npz") as z:
            arrays = {k: z[k] for k in z.files}
        change(arrays)
        np.savez(d / "weights.npz", **arrays)
    return edit


def _nan(a: dict[str, np.ndarray]) -> None:
    a["W1"][3, 4] = np.nan


def _shape(a: dict[str, np.ndarray]) -> None:
    a["W0"] = a["W0"][:, :30]


def _drop(a: dict[str, np.ndarray]) -> None:
    del a["y_std"]


@pytest.mark.parametrize(("edit", "message"), [
    (_edit_json("version", 99), "unknown version 99"),
    (_edit_json("feature_set", "telepathy"), "unknown feature set 'telepathy'"),
    (_edit_json("inputs", ["dr"]), "do not match feature set 'paper'"),
    (_edit_json("layers", [6, 40, 3]), "missing array W2|has shape"),
    (_edit_json("activation", "sigmoid"), "unknown activation"),
    (_edit_json("adaptation", {"mode": "magic", "alpha": 0.1, "steps": 1, "lambda": 1}),
     "unknown adaptation mode"),
    (_edit_json("adaptation", {"mode": "gradient", "alpha": -1, "steps": 1, "lambda": 1}),
     "alpha must be a number in"),
    (_edit_weights(_nan), "W1 holds NaN"),
    (_edit_weights(_shape), "W0 has shape"),
    (_edit_weights(_drop), "y_std missing"),
    (lambda d: (d / "model.json").write_text("{not json"), "not valid JSON"),
    (lambda d: (d / "weights.npz").write_bytes(b"garbage"), "cannot read"),
    (lambda d: (d / "weights.npz").unlink(), "missing weights.npz"),
])
def test_corrupt_artifacts_are_refused_with_the_reason(tmp_path: Path,
                                                       edit: Callable[[Path], None],
                                                       message: str) -> None:
    _model().save(tmp_path / "m")
    edit(tmp_path / "m")
    with pytest.raises(ModelError, match=message):
        load_model(tmp_path / "m")


def test_a_model_for_other_features_or_another_rate_is_refused(tmp_path: Path) -> None:
    _model("paper").save(tmp_path / "m")
    with pytest.raises(ModelError, match="uses feature set 'paper', 'state' needed"):
        load_model(tmp_path / "m", feature_set_name="state")
    with pytest.raises(ModelError, match=r"trained at a 0.05 s setpoint period, asked to fly at 0.02"):
        load_model(tmp_path / "m", dt=0.02)


@pytest.mark.parametrize("name", ["paper-table1-pd", "paper-table1-px4", "paper-rollbias-pd",
                                  "paper-rollbias-px4", "broad-state-pd", "broad-state-px4",
                                  "broad-residual-pd", "broad-residual-px4"])
def test_shipped_models_load_and_carry_their_provenance(name: str) -> None:
    root = Path(__file__).resolve().parents[1] / "params" / "models" / name
    m = load_model(root)
    t = m.meta["training"]
    assert t["fc"] in ("pd", "px4")
    assert name.endswith(t["fc"])
    assert t["tasks"]
    assert "metrics" in m.meta
    # no training task is a held-out test fault, and propeller 4 (PX4 motor 4) is never hit;
    # the broad set also keeps a band around each (the paper's own sets train on b = -0.06 and
    # test b = -0.05, as the paper does)
    band = 0.02 if name.startswith("broad") else 1e-9
    for task in t["tasks"]:
        for f in task["faults"]:
            if f["kind"] == "thrust_loss":
                assert f["rotor"] != 4
                assert not (f["rotor"] == 3 and abs(f["efficiency"] - 0.7) < band)
            if f["kind"] == "attitude_bias":
                assert min(abs(f["roll_rad"] - b) for b in (-0.14, -0.17, -0.05)) >= band
