"""Training: the CLI's dataset -> train path, first- and second-order MAML, closed form, and a
retrain on a small budget with the shipped seed landing near the shipped model's loss."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch")

from companion.learning.config import load_learning_config
from companion.learning.dataset import generate, load_spec
from companion.learning.model import load_model
from companion.learning.training import train_model

ROOT = Path(__file__).resolve().parents[1]


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "companion", "--log-level", "WARNING", *args],
                          capture_output=True, text=True, timeout=600, check=False, cwd=ROOT)


def test_cli_dataset_then_train_makes_a_loadable_model(tmp_path: Path) -> None:
    r = _run("dataset", "--spec", "params/datasets/paper-rollbias.yaml", "--out",
             str(tmp_path / "ds"), "--fc", "px4")
    assert r.returncode == 0, r.stderr
    assert "5 tasks, 15 flights" in r.stdout
    assert json.loads((tmp_path / "ds" / "meta.json").read_text())["fc"] == "px4"
    r = _run("train", "--data", str(tmp_path / "ds"), "--out", str(tmp_path / "m"),
             "--features", "paper", "--mode", "gradient", "--first-order", "--iterations", "60")
    assert r.returncode == 0, r.stderr
    m = load_model(tmp_path / "m", feature_set_name="paper", dt=0.05)
    assert m.meta["training"]["fc"] == "px4"
    assert m.meta["training"]["config"]["first_order"] is True


def test_cli_errors_are_clear(tmp_path: Path) -> None:
    r = _run("train", "--data", str(tmp_path / "nothing"), "--out", str(tmp_path / "m"))
    assert r.returncode == 2
    assert "missing data.npz" in r.stderr or "missing meta.json" in r.stderr
    r = _run("dataset", "--spec", "missions/paper-slalom.yaml", "--out", str(tmp_path / "x"))
    assert r.returncode == 2
    assert "missing key" in r.stderr


@pytest.mark.parametrize("mode", ["gradient", "closed_form"])
def test_training_lowers_the_loss_after_adaptation(tmp_path: Path, mode: str) -> None:
    ds = generate(load_spec(ROOT / "params/datasets/paper-rollbias.yaml"))
    cfg = dataclasses.replace(load_learning_config(), meta_batch=5)
    m = train_model(ds, cfg, features="paper_residual", mode=mode, iterations=200)
    metrics = m.meta["metrics"]
    assert np.isfinite(list(metrics.values())).all()
    assert metrics["validation_adapted"] < metrics["validation_unadapted"]


def test_retraining_a_shipped_model_with_its_seed_reproduces_its_loss() -> None:
    """broad-residual-pd (closed form, the cheapest shipped model to make: about 30 s) made again
    from its dataset spec and the shipped seed lands on the shipped validation loss."""
    shipped = load_model(ROOT / "params/models/broad-residual-pd")
    cfg = load_learning_config()
    assert shipped.meta["training"]["config"]["seed"] == cfg.seed
    ds = generate(load_spec(ROOT / "params/datasets/broad.yaml"), fc="pd")
    m = train_model(ds, cfg, features=shipped.features.name, mode=shipped.meta["training"]["mode"])
    ours = m.meta["metrics"]["validation_adapted"]
    theirs = shipped.meta["metrics"]["validation_adapted"]
    assert ours == pytest.approx(theirs, rel=0.2), (ours, theirs)
    assert ours < m.meta["metrics"]["validation_unadapted"]
