"""Datasets from flights flown (companion/learning/logdata.py) and fine-tuning on them.

The logs here are written by the companion's own FlightLog writer, step by step, with a known
motion; tests/test_fly_e2e.py builds one from three real flights against the SITL."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from companion.flight import flightlog
from companion.flight.flightlog import FlightLog
from companion.learning import logdata
from companion.learning.dataset import DatasetError, load_dataset
from companion.learning.logdata import MIN_STEPS, dataset_from_logs
from companion.tracker import Command, Phase

DT = 0.05
ACCEL = np.array([0.4, -0.2, 0.0])  # m/s^2: the reference's constant acceleration


def write_log(path: Path, n: int, *, rate_hz: float = 20.0, fault: str = "F1star",
              damaged: tuple[tuple[int, ...], tuple[int, ...]] = ((), ())) -> Path:
    """n steps of a reference accelerating at ACCEL; the vehicle 1 cm behind it. `damaged`:
    the steps not logged (a missing step) and those with a NaN position."""
    skip, nan_at = damaged
    log = FlightLog(path, {"vehicle": "x500", "mission": "m", "method": "none", "fault": fault,
                           "rate_hz": f"{rate_hz:g}", "time_scale": "1"})
    dt = 1.0 / rate_hz
    for k in range(n):
        if k in skip:
            continue
        t = k * dt
        p_d, v_d = 0.5 * ACCEL * (t + dt) ** 2, ACCEL * (t + dt)
        p = 0.5 * ACCEL * t**2 - 0.01
        if k in nan_at:
            p = np.full(3, np.nan)
        nan3 = np.full(3, np.nan)
        cmd = Command(t, p_d + 0.002, v_d, p_d, v_d, np.full(3, 0.002), nan3, nan3, nan3, None,
                      False, False, Phase.UNCORRECTED)
        log.step(cmd, p, ACCEL * t, relearned=False, step_ms=0.1, late_ms=0.0, latency_ms=1.0)
    log.close()
    return path


def test_a_flight_log_becomes_samples_as_flown(tmp_path: Path) -> None:
    ds = dataset_from_logs([write_log(tmp_path / "a.csv", 200)], name="mine")
    assert ds.n_flights == 1
    assert ds.meta["dt"] == pytest.approx(DT)
    assert ds.task_names == ["x500/F1star"]
    f = ds.flight(0)
    t = np.arange(200) * DT
    # the state received, the setpoint sent (r, with its 2 mm correction), the reference
    np.testing.assert_allclose(f["p"], 0.5 * ACCEL * t[:, None] ** 2 - 0.01, atol=1e-5)
    np.testing.assert_allclose(f["sp"] - f["ref_p"], 0.002, atol=1e-5)
    np.testing.assert_allclose(f["ref_a"], np.broadcast_to(ACCEL, (200, 3)), atol=1e-3)
    assert np.isnan(f["q"]).all()  # not in the log, read by no feature set


def test_missing_steps_and_bad_values_cut_the_flight(tmp_path: Path) -> None:
    log = write_log(tmp_path / "a.csv", 280, damaged=((100,), (250,)))
    ds = dataset_from_logs([log], name="mine")
    lengths = np.diff(ds.arrays["flight_offsets"])
    assert lengths.tolist() == [100, 149]  # 0-99 | 101-249 | the NaN | 251-279: 29, too short
    assert ds.meta["cut"] == [f"{log}: 29 steps at t=12.55 s dropped (shorter than {MIN_STEPS})"]


def test_logs_at_different_rates_are_refused(tmp_path: Path) -> None:
    a = write_log(tmp_path / "a.csv", 100)
    b = write_log(tmp_path / "b.csv", 100, rate_hz=50.0)
    with pytest.raises(DatasetError, match=r"different setpoint periods: 50 ms .* and 20 ms"):
        dataset_from_logs([a, b], name="mine")


def test_a_damaged_log_is_refused_by_file_and_line(tmp_path: Path,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    log = write_log(tmp_path / "a.csv", 60)
    lines = log.read_text().splitlines()
    header = sum(line.startswith("#") for line in lines) + 1  # comments and the column row
    cut_off = lines[: header + 5] + [lines[header + 5][:30]]
    log.write_text("\n".join(cut_off) + "\n")
    cut_msg = rf"a.csv:{header + 6}: \d fields, expected 38 \(a row cut off\?\)"
    with pytest.raises(DatasetError, match=cut_msg):
        dataset_from_logs([log], name="mine")
    fields = lines[header + 2].split(",")
    fields[2] = "north"
    log.write_text("\n".join([*lines[: header + 2], ",".join(fields)]) + "\n")
    with pytest.raises(DatasetError, match=rf"a.csv:{header + 3}: p_x is 'north', not a number"):
        dataset_from_logs([log], name="mine")
    monkeypatch.setattr(flightlog, "MAX_LOG_BYTES", 1000)
    with pytest.raises(DatasetError, match=r"more than a flight log's 1000 .* refused unread"):
        dataset_from_logs([write_log(tmp_path / "b.csv", 60)], name="mine")
    with pytest.raises(DatasetError, match="no such file"):
        dataset_from_logs([tmp_path / "nowhere.csv"], name="mine")
    monkeypatch.setattr(logdata, "MAX_LOGS", 1)
    with pytest.raises(DatasetError, match="2 logs, more than 1"):
        dataset_from_logs([log, log], name="mine")


def companion(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "companion", *args], capture_output=True,
                          text=True, timeout=600, check=False)


def test_dataset_takes_a_spec_or_logs_not_both(tmp_path: Path) -> None:
    log = write_log(tmp_path / "a.csv", 60)
    for args in ((), ("--spec", "paper-table1", "--from-log", str(log))):
        res = companion("dataset", *args, "--out", str(tmp_path / "ds"))
        assert res.returncode == 2
        assert "give exactly one of --spec (fly a spec in the SITL) or --from-log" in res.stderr


def test_fine_tuning_a_shipped_model_on_logs(tmp_path: Path) -> None:
    """`dataset --from-log` then `train --init`: the shipped model's feature set, mode and
    normalization kept, its start recorded beside the result."""
    pytest.importorskip("torch")
    logs = [str(write_log(tmp_path / f"{i}.csv", 160, fault=f"f{i % 2}")) for i in range(6)]
    res = companion("dataset", "--from-log", *logs, "--out", str(tmp_path / "ds"))
    assert res.returncode == 0, res.stderr
    assert "2 task(s), 6 stretches, 48 s of flight from 6 log(s)" in res.stdout
    assert load_dataset(tmp_path / "ds").task_names == ["x500/f0", "x500/f1"]
    res = companion("train", "--data", str(tmp_path / "ds"), "--init", "broad-state-px4",
                    "--iterations", "20", "--out", str(tmp_path / "m"))
    assert res.returncode == 0, res.stderr
    assert "closed_form model on state features" in res.stdout
    meta = json.loads((tmp_path / "m" / "model.json").read_text())
    shipped = Path(__file__).resolve().parents[1] / "params" / "models" / "broad-state-px4"
    assert meta["feature_set"] == "state"
    assert meta["layers"] == json.loads((shipped / "model.json").read_text())["layers"]
    assert meta["training"]["init"] == str(shipped)
    with np.load(tmp_path / "m" / "weights.npz") as new, np.load(shipped / "weights.npz") as old:
        for name in ("x_mean", "x_std", "y_mean", "y_std"):
            np.testing.assert_array_equal(new[name], old[name])
    assert np.isfinite(meta["metrics"]["init_validation_adapted"])
    assert np.isfinite(meta["metrics"]["validation_adapted"])


def test_trained_models_are_scored_on_a_users_flights(tmp_path: Path) -> None:
    """`predict-report --flights DS --models ...`: no training, no torch; the naive predictors'
    errors on a known motion are what physics says they are."""
    logs = [str(write_log(tmp_path / f"{i}.csv", 160, fault=f"f{i % 2}")) for i in range(4)]
    assert companion("dataset", "--from-log", *logs, "--out", str(tmp_path / "ds")).returncode == 0
    res = companion("predict-report", "--flights", str(tmp_path / "ds"), "--models",
                    "broad-state-px4", "--out", str(tmp_path / "r"))
    assert res.returncode == 0, res.stderr
    rows = json.loads((tmp_path / "r" / "prediction.json").read_text())
    assert {r["scenario"] for r in rows} == {"x500/f0", "x500/f1", "all flights"}
    by = {(r["scenario"], r["predictor"]): r for r in rows}
    # constant acceleration a: constant velocity misses by a dt^2 / 2 after one step, by
    # a (h dt)^2 / 2 after h = 5 (and v is logged exactly: v = a t)
    a = float(np.linalg.norm(ACCEL))
    cv = by[("all flights", "constant-velocity")]
    assert cv["one_step_cm"] == pytest.approx(100 * a * DT**2 / 2, rel=1e-3)
    assert cv["rollout_cm"] == pytest.approx(100 * a * (5 * DT) ** 2 / 2, rel=1e-3)
    model = by[("all flights", "broad-state-px4, adapted on K=20")]
    assert np.isfinite(model["one_step_cm"])
    assert np.isfinite(model["rollout_cm"])
    res = companion("predict-report", "--flights", str(tmp_path / "ds"), "--out",
                    str(tmp_path / "r"))
    assert res.returncode == 2
    assert "name the models to score with --models" in res.stderr
    # the scoring path loads no torch (a companion computer has only the flight extra)
    probe = subprocess.run([sys.executable, "-c", "import sys, companion.learning.report; "
                            "print('torch' in sys.modules)"], capture_output=True, text=True,
                           timeout=120, check=True)
    assert probe.stdout.strip() == "False"
