"""The evaluator: deterministic closed-loop rows, the JSON contract, held-out faults, the CLI."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from companion.evaluation.evaluate import JSON_KEYS, Row, evaluate, write_json
from companion.evaluation.holdout import same_fault, training_faults
from companion.evaluation.tuning import load_tuning_set
from companion.scenarios import load_scenarios
from sitl.faults import ThrustLoss

VARIANTS = ("baseline", "no_predictor", "paper", "best")


@pytest.fixture(scope="module")
def small_eval() -> list[Row]:
    rows, _ = evaluate(scenarios=["F1*-slalom"], fcs=["pd"], variants=VARIANTS, runs=2,
                       workers=1, progress=False)
    return rows


def test_rows_are_deterministic(small_eval: list[Row]) -> None:
    again, _ = evaluate(scenarios=["F1*-slalom"], fcs=["pd"], variants=VARIANTS, runs=2,
                        workers=1, progress=False)
    for a, b in zip(small_eval, again, strict=True):
        # everything but the compute times repeats exactly
        assert (a.avg_dev_cm, a.worst_avg_dev_cm, a.max_dev_cm, a.track_err_cm, a.relearns) == \
            (b.avg_dev_cm, b.worst_avg_dev_cm, b.max_dev_cm, b.track_err_cm, b.relearns)


def test_the_fault_shows_and_the_corrections_reduce_it(small_eval: list[Row]) -> None:
    by = {r.variant: r for r in small_eval}
    assert by["baseline"].avg_dev_cm > 10.0  # 70 % thrust on a rotor: the paper's 18 cm
    assert by["no_predictor"].avg_dev_cm < by["baseline"].avg_dev_cm / 2
    assert by["paper"].avg_dev_cm < by["baseline"].avg_dev_cm / 2
    assert by["paper"].relearns > 0  # the monitor fires with the paper's 6-D model
    assert by["best"].avg_dev_cm < by["no_predictor"].avg_dev_cm


def test_json_has_exactly_the_published_keys(small_eval: list[Row], tmp_path: Path) -> None:
    out = tmp_path / "eval.json"
    write_json(small_eval, out)
    doc = json.loads(out.read_text())
    assert set(doc) == {"rows"}
    for row in doc["rows"]:
        assert tuple(row) == JSON_KEYS
        assert row["fc"] in ("pd", "px4")
        assert isinstance(row["relearns"], int)
        assert isinstance(row["avg_dev_cm"], float)


def test_test_faults_are_held_out_of_training_and_tuning() -> None:
    tests = [f for s in load_scenarios() for f in s.faults]
    training = list(training_faults())
    tuning = [f for fl in load_tuning_set().flights for f in fl.faults]
    assert training
    assert tuning
    for f in training:
        # the paper's propeller 4 (PX4 motor 4) is in no training task: F2* extrapolates
        assert not (isinstance(f, ThrustLoss) and f.rotor == 4), f
    for test_fault in tests:
        for f in training + tuning:
            # not equal (the paper itself trains on -0.18 rad and tests -0.17 rad)
            assert not same_fault(test_fault, f), (test_fault, f)


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "companion", *args], capture_output=True,
                          text=True, timeout=600, check=False)


def test_cli_writes_table_json_and_figures(tmp_path: Path) -> None:
    res = run_cli("eval", "--only", "bias-0.05", "--fc", "pd", "--variants",
                  "baseline,no_predictor", "--runs", "1", "--workers", "1",
                  "--json", str(tmp_path / "e.json"), "--plots", str(tmp_path / "fig"))
    assert res.returncode == 0, res.stderr
    assert "bias-0.05" in res.stdout
    assert "no_predictor" in res.stdout
    rows = json.loads((tmp_path / "e.json").read_text())["rows"]
    assert [r["variant"] for r in rows] == ["baseline", "no_predictor"]
    assert (tmp_path / "fig" / "bias-0.05_pd.png").stat().st_size > 10_000


@pytest.mark.parametrize(("args", "message"), [
    (("--only", "F9*-nowhere"), "no scenario named F9*-nowhere"),
    (("--variants", "magic"), "unknown variant magic"),
])
def test_cli_refuses_unknown_names(args: tuple[str, ...], message: str) -> None:
    res = run_cli("eval", "--fc", "pd", "--runs", "1", *args)
    assert res.returncode == 2
    assert message in res.stderr
