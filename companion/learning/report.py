"""The prediction report: every predictor, feature set and adaptation mode on held-out faults."""

from __future__ import annotations

import json
import logging
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from companion.learning.config import LearningConfig
from companion.learning.dataset import Dataset
from companion.learning.features import feature_set
from companion.learning.model import Adaptation, Model
from companion.learning.network import Network
from companion.learning.prediction import (
    TestFlight,
    adapt_on_flight,
    fly_scenario,
    mean_errors,
    model_errors,
    naive_errors,
    split_validation,
    tune_adaptation,
    windows,
)
from companion.scenarios import load_scenarios

log = logging.getLogger(__name__)
HORIZON = 5
SPAN = 40  # steps scored after each adaptation window (2 s at 20 Hz)
DEFAULT_SCENARIOS = ["F1*-slalom", "F2*-slalom", "bias-0.14"]


@dataclass(frozen=True)
class Row:
    scenario: str
    fc: str
    feature_set: str
    adaptation: str
    predictor: str
    one_step_cm: float
    rollout_cm: float


def prediction_report(ds: Dataset, cfg: LearningConfig, *, feature_sets: list[str],
                      iterations: int | None = None, scenarios: list[str] | None = None,
                      k: int | None = None, progress: bool = False,
                      estimate: str = "ideal") -> list[Row]:
    """Train meta, multi-task and random models on `ds`; score them on the test scenarios,
    recorded through the `estimate` profile (what the predictor sees and must foresee)."""
    # torch (the train extra) is needed here only: flights_report scores without it
    from companion.learning.maml import standardization  # noqa: PLC0415
    from companion.learning.training import train_model  # noqa: PLC0415

    k = k or cfg.support
    fc = str(ds.meta["fc"])
    flights = [fly_scenario(s, fc=fc, vehicle=str(ds.meta["vehicle"]), rate_hz=1.0 / ds.dt,
                            estimate=estimate, estimate_seed=cfg.seed + 1000 + i)
               for i, s in enumerate(load_scenarios(names=scenarios or DEFAULT_SCENARIOS))]
    rows: list[Row] = []
    wins = {f.name: windows(f, k, HORIZON, SPAN) for f in flights}
    for f in flights:
        per = [naive_errors(f, ks, HORIZON) for _, ks in wins[f.name]]
        for name in per[0]:
            e = mean_errors([p[name] for p in per])
            rows.append(Row(f.name, fc, "-", "-", name, e.one_step_cm, e.rollout_cm))
    for fs_name in feature_sets:
        fs = feature_set(fs_name)
        train, val = split_validation(ds.samples(fs))
        meta = {mode: train_model(ds, cfg, features=fs_name, mode=mode, iterations=iterations,
                                  progress=progress)
                for mode in ("gradient", "closed_form")}
        pretrained = train_model(ds, cfg, features=fs_name, mode="pretrain",
                                 iterations=iterations, progress=progress)
        rng = np.random.default_rng(cfg.seed + 1)
        random_init = Model(fs, Network.init((fs.n_in, *cfg.hidden, fs.n_out), cfg.activation, rng),
                            *standardization(train), dt=ds.dt,
                            adaptation=Adaptation(steps=cfg.adapt_steps))
        for mode in ("gradient", "closed_form"):
            # the meta-learned model flies with the step size or λ it was shipped with (tuned
            # on validation flights of the training tasks); the rivals get the same tuning
            tuned = {"meta-learned": meta[mode],
                     "random init": tune_adaptation(random_init, val, k, mode, seed=cfg.seed,
                                                    span=cfg.query_span),
                     "multi-task pretrained": tune_adaptation(pretrained, val, k, mode,
                                                              seed=cfg.seed, span=cfg.query_span)}
            for f in flights:
                before = mean_errors([model_errors(meta[mode], f, HORIZON, ks)
                                      for _, ks in wins[f.name]])
                rows.append(Row(f.name, fc, fs_name, mode, "meta-learned, not adapted",
                                before.one_step_cm, before.rollout_cm))
                for name, model in tuned.items():
                    e = mean_errors([model_errors(adapt_on_flight(model, f, k, w), f, HORIZON, ks)
                                     for w, ks in wins[f.name]])
                    rows.append(Row(f.name, fc, fs_name, mode, f"{name}, adapted on K={k}",
                                    e.one_step_cm, e.rollout_cm))
            log.info("%s %s done", fs_name, mode)
    return rows


def dataset_flights(ds: Dataset) -> dict[str, list[TestFlight]]:
    """A dataset's flights (a user's own, from `dataset --from-log`) as test flights, by task."""
    out: dict[str, list[TestFlight]] = {}
    for f in range(ds.n_flights):
        task = ds.task_names[int(ds.arrays["flight_task"][f])]
        fl = ds.flight(f)
        out.setdefault(task, []).append(TestFlight(f"{task}#{f}", fl["p"], fl["v"], fl["sp"],
                                                   fl["sp_v"], fl["ref_a"], ds.dt))
    return out


def flights_report(ds: Dataset, models: dict[str, Model], *, k: int) -> list[Row]:
    """Score trained models, no training: each adapts on K samples at every window of every
    flight (the in-flight protocol, repeated along the flight) and predicts the steps after.
    Rows per task of the dataset and over all of its flights; errors are on the dataset's
    positions (on a user's log: the estimate the companion flew on)."""
    fc = str(ds.meta.get("fc", "-"))
    by_task = dataset_flights(ds)
    groups = {**by_task, "all flights": [f for fs in by_task.values() for f in fs]}
    rows: list[Row] = []
    for task, flights in groups.items():
        wins = [(f, w, ks) for f in flights for w, ks in windows(f, k, HORIZON, SPAN)]
        if not wins:
            log.warning("%s: no flight is longer than %d steps; not scored", task,
                        k + HORIZON + SPAN // 2)
            continue
        per = [naive_errors(f, ks, HORIZON) for f, _, ks in wins]
        for name in per[0]:
            e = mean_errors([p[name] for p in per])
            rows.append(Row(task, fc, "-", "-", name, e.one_step_cm, e.rollout_cm))
        for name, model in models.items():
            e = mean_errors([model_errors(adapt_on_flight(model, f, k, w), f, HORIZON, ks)
                             for f, w, ks in wins])
            rows.append(Row(task, fc, model.features.name, model.adaptation.mode,
                            f"{name}, adapted on K={k}", e.one_step_cm, e.rollout_cm))
    return rows


def markdown(rows: list[Row]) -> str:
    lines = ["| scenario | fc | features | adaptation | predictor | one-step (cm) | "
             f"{HORIZON}-step (cm) |", "|---|---|---|---|---|---:|---:|"]
    lines += [f"| {r.scenario} | {r.fc} | {r.feature_set} | {r.adaptation} | {r.predictor} | "
              f"{r.one_step_cm:.4f} | {r.rollout_cm:.4f} |" for r in rows]
    return "\n".join(lines)


def verdicts(rows: list[Row]) -> list[str]:
    """Where the adapted meta-model fails to beat random init or multi-task pretraining."""
    out = []
    groups: dict[tuple[str, str, str], dict[str, Row]] = {}
    for r in rows:
        if r.feature_set != "-":
            groups.setdefault((r.scenario, r.feature_set, r.adaptation), {})[r.predictor.split(",")[0]] = r
    for (scen, fs, mode), g in groups.items():
        meta = g.get("meta-learned")
        for rival in ("random init", "multi-task pretrained"):
            other = g.get(rival)
            if meta is None or other is None:
                continue
            for metric in ("one_step_cm", "rollout_cm"):
                if getattr(meta, metric) >= getattr(other, metric):
                    out.append(f"{scen} / {fs} / {mode}: meta {getattr(meta, metric):.3f} cm does "
                               f"not beat {rival} {getattr(other, metric):.3f} cm ({metric})")
    return out


def write_report(rows: list[Row], out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / "prediction.json").write_text(json.dumps([asdict(r) for r in rows], indent=2) + "\n")
    (out / "prediction.md").write_text(markdown(rows) + "\n")
