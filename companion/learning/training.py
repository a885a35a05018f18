"""`companion train`: one model from one dataset, with its provenance and validation metrics."""

from __future__ import annotations

import datetime as dt_
from dataclasses import asdict, replace

from companion.learning.config import LearningConfig
from companion.learning.dataset import Dataset, code_revision
from companion.learning.features import feature_set
from companion.learning.maml import meta_train
from companion.learning.model import Model
from companion.learning.prediction import adaptation_loss, split_validation, tune_adaptation


def train_model(ds: Dataset, cfg: LearningConfig, *, features: str, mode: str,
                iterations: int | None = None, progress: bool = False,
                init: Model | None = None, init_from: str | None = None) -> Model:
    """Meta-train (or pretrain) on the dataset's tasks; every 5th flight is held for validation.
    With `init` (fine-tuning), training starts from that model, its layers and normalization
    kept, and the best checkpoint on the held-out flights is kept, the start included: a
    fine-tuned model is never worse than its start where it is measured."""
    fs = feature_set(features)
    train, val = split_validation(ds.samples(fs))
    k = cfg.support

    def validate(m: Model) -> float:
        return adaptation_loss(m, val, k, 60, cfg.seed, span=cfg.query_span)

    metrics: dict[str, float] = {}
    if init is not None:
        # the start's own shape (a linear model has no hidden layer), whatever the config's
        cfg = replace(cfg, hidden=init.net.sizes[1:-1], activation=init.net.activation)
        metrics["init_validation_adapted"] = validate(init)
    elif mode != "pretrain" and cfg.init == "pretrain":
        init, pre = meta_train(train, fs, cfg, "pretrain", dt=ds.dt, iterations=iterations,
                               progress=progress)
        metrics["pretrain_final_loss"] = pre["final_loss"]
    model, m = meta_train(train, fs, cfg, mode, dt=ds.dt, iterations=iterations,
                          progress=progress, init=init, validate=validate)
    metrics.update({f"train_{k}": v for k, v in m.items()})
    # The step size (or ridge λ) the model flies with is chosen on held-out flights of the
    # training tasks: a meta-learned λ fits the training flights and overfits new ones.
    adapt_mode = "closed_form" if mode == "closed_form" else "gradient"
    metrics["meta_learned_" + ("lambda" if adapt_mode == "closed_form" else "alpha")] = (
        model.adaptation.ridge_lambda if adapt_mode == "closed_form" else model.adaptation.alpha)
    model = tune_adaptation(model, val, k, adapt_mode, seed=cfg.seed, span=cfg.query_span)
    unadapted = model.with_adaptation(steps=0, mode="gradient")
    metrics["validation_unadapted"] = adaptation_loss(unadapted, val, k, 100, cfg.seed,
                                                      span=cfg.query_span)
    metrics["validation_adapted"] = adaptation_loss(model, val, k, 100, cfg.seed,
                                                    span=cfg.query_span)
    meta = {
        "training": {
            "dataset": ds.meta.get("name"), "dataset_created": ds.meta.get("created"),
            "dataset_revision": ds.meta.get("code_revision"), "fc": ds.meta.get("fc"),
            "vehicle": ds.meta.get("vehicle"), "tasks": ds.meta.get("tasks"),
            "mode": mode, "init": init_from,
            "config": asdict(cfg) | ({"iterations": iterations} if iterations else {}),
            "code_revision": code_revision(),
            "created": dt_.datetime.now(dt_.UTC).isoformat(timespec="seconds"),
            "cleaning": ds.cleaning,
        },
        "metrics": metrics,
    }
    return replace(model, meta=meta)
