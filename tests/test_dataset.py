"""Datasets: the paper's x and y, the stored raw states, validation, and the held-out faults."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from companion.learning.dataset import DatasetError, generate, load_dataset, load_spec
from companion.learning.features import feature_set, flight_samples
from sitl.faults import AttitudeBias, ThrustLoss

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def rollbias(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("ds") / "rollbias"
    generate(load_spec(ROOT / "params/datasets/paper-rollbias.yaml")).save(out)
    return out


def test_paper_rollbias_set_is_the_papers(rollbias: Path) -> None:
    ds = load_dataset(rollbias)
    assert ds.task_names == ["b-0.18", "b-0.12", "b-0.06", "b+0.06", "b+0.12"]
    assert ds.n_flights == 15  # five biases x three average speeds
    meta = json.loads((rollbias / "meta.json").read_text())
    for key in ("dt", "fc", "vehicle", "seed", "code_revision", "tasks"):
        assert key in meta
    assert meta["tasks"][0]["faults"][0] == {"kind": "attitude_bias", "onset_s": 0.0,
                                             "ramp_s": 0.0, "roll_rad": -0.18, "pitch_rad": 0.0}


def test_x_and_y_are_the_papers_definitions(rollbias: Path) -> None:
    """x = [p_d(k+1), v_d(k+1)] - [p(k), v(k)], y = p(k+1) - p(k), worked out by hand."""
    ds = load_dataset(rollbias)
    fl = ds.flight(4)
    x, y = flight_samples(feature_set("paper"), fl["p"], fl["v"], fl["sp"], fl["sp_v"],
                          fl["ref_a"], ds.dt)
    k = 37  # sample rows start at step 1
    assert np.allclose(x[k - 1], np.concatenate([fl["sp"][k] - fl["p"][k], fl["sp_v"][k] - fl["v"][k]]))
    assert np.allclose(y[k - 1], fl["p"][k + 1] - fl["p"][k])
    # without a perturbation the setpoint is the desired trajectory at k+1
    assert np.allclose(fl["sp"][:-1], fl["ref_p"][:-1])
    assert np.isnan(fl["sp"][-1]).all()  # nothing is sent after the last step
    state = feature_set("state")
    xs, ys = flight_samples(state, fl["p"], fl["v"], fl["sp"], fl["sp_v"], fl["ref_a"], ds.dt)
    a_k = (fl["v"][k] - fl["v"][k - 1]) / ds.dt
    assert np.allclose(xs[k - 1, 9:12], a_k)  # measured acceleration, from telemetry only
    assert np.allclose(ys[k - 1, :3], fl["p"][k + 1] - fl["p"][k] - fl["v"][k] * ds.dt)


def test_nan_rows_are_dropped_and_reported(rollbias: Path, tmp_path: Path) -> None:
    ds = load_dataset(rollbias)
    a, b = ds.arrays["flight_offsets"][2:4]
    ds.arrays["v"][a + 10] = np.nan
    ds.save(tmp_path / "dirty")
    dirty = load_dataset(tmp_path / "dirty")
    per_task = dirty.samples(feature_set("paper"))
    assert any("flight 2" in line and "NaN" in line for line in dirty.cleaning)
    assert all(np.isfinite(x).all() for task in per_task for x, _ in task)
    assert b > a


def test_mismatched_or_missing_arrays_are_refused(rollbias: Path, tmp_path: Path) -> None:
    ds = load_dataset(rollbias)
    ds.arrays["p"] = ds.arrays["p"][:-5]
    ds.save(tmp_path / "short")
    with pytest.raises(DatasetError, match=r"p has shape .* \(arrays of different lengths\)"):
        load_dataset(tmp_path / "short")
    shutil.copytree(rollbias, tmp_path / "nometa")
    (tmp_path / "nometa" / "meta.json").unlink()
    with pytest.raises(DatasetError, match=r"missing meta\.json"):
        load_dataset(tmp_path / "nometa")


def test_the_broad_distribution_holds_out_the_test_faults() -> None:
    spec = load_spec(ROOT / "params/datasets/broad.yaml")
    assert len(spec.tasks) == 400
    kinds = {type(f).__name__ for t in spec.tasks for f in t.faults}
    assert {"ThrustLoss", "AttitudeBias", "Wind"} <= kinds
    for t in spec.tasks:
        for f in t.faults:
            if isinstance(f, ThrustLoss):
                assert f.rotor != 4  # the paper's propeller 4 is never seen
                assert not (f.rotor == 3 and abs(f.efficiency - 0.7) < 0.03)
            if isinstance(f, AttitudeBias):
                assert min(abs(f.roll_rad - b) for b in (-0.14, -0.17, -0.05)) >= 0.02
    assert any(f.onset_s > 0 for t in spec.tasks for f in t.faults)  # switching mid-flight
    assert any(f.ramp_s > 0 for t in spec.tasks for f in t.faults)  # ramping
