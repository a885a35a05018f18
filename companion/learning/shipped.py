"""The shipped models (params/models.yaml): list them, rebuild them with one command."""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, replace
from pathlib import Path

from companion.learning.config import hidden_problem
from mtcommon.data import data_path, params_dir
from mtcommon.yamlio import FileError, locate, read_yaml

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ShippedModel:
    name: str
    dataset: Path
    fc: str
    features: str
    mode: str
    # hidden-layer widths instead of params/learning.yaml's (None: those; (): a linear model)
    hidden: tuple[int, ...] | None = None

    @property
    def directory(self) -> Path:
        return params_dir() / "models" / self.name


def shipped_models(path: Path | None = None) -> list[ShippedModel]:
    p = path or params_dir() / "models.yaml"
    data, root = read_yaml(p)
    entries = data.get("models") if isinstance(data, dict) else None
    if not isinstance(entries, list):
        raise FileError(f"{p}:1: expected `models:` with a list")
    out = []
    for i, e in enumerate(entries):
        if not isinstance(e, dict) or not {"name", "dataset", "fc", "features", "mode"} <= e.keys():
            raise FileError(f"{locate(p, root, ['models', i])}: needs name, dataset, fc, "
                            "features and mode")
        hidden = e.get("hidden")
        problem = hidden_problem(hidden) if hidden is not None else ""
        if problem:
            raise FileError(f"{locate(p, root, ['models', i, 'hidden'])}: {problem}")
        out.append(ShippedModel(str(e["name"]), data_path(str(e["dataset"])), str(e["fc"]),
                                str(e["features"]), str(e["mode"]),
                                None if hidden is None else tuple(hidden)))
    return out


def list_models() -> list[str]:
    lines = []
    for m in shipped_models():
        state = "present" if (m.directory / "model.json").is_file() else "missing"
        net = "" if m.hidden is None else f" hidden {list(m.hidden)}"
        lines.append(f"{m.name:20} {m.features:15} {m.mode:12} fc {m.fc:4} {state}{net}")
    return lines


def rebuild(work: Path, only: list[str] | None = None, iterations: int | None = None,
            target: Path | None = None) -> list[str]:
    """Regenerate each model's dataset (cached per spec and FC in `work`) and retrain it into
    params/models/NAME (or into `target`/NAME, leaving the shipped one alone)."""
    from companion.learning.config import load_learning_config
    from companion.learning.dataset import generate, load_dataset, load_spec
    from companion.learning.training import train_model

    models = shipped_models()
    if only is not None:
        unknown = sorted(set(only) - {m.name for m in models})
        if unknown:
            raise ValueError(f"no shipped model named {', '.join(unknown)}")
        models = [m for m in models if m.name in only]
    cfg = load_learning_config()
    done = []
    for m in models:
        t0 = time.perf_counter()
        spec = load_spec(m.dataset)
        data_dir = work / f"{spec.name}-{m.fc}"
        if not (data_dir / "meta.json").is_file():
            generate(spec, fc=m.fc).save(data_dir)
        t1 = time.perf_counter()
        mine = cfg if m.hidden is None else replace(cfg, hidden=m.hidden)
        model = train_model(load_dataset(data_dir), mine, features=m.features, mode=m.mode,
                            iterations=iterations)
        model.save(m.directory if target is None else target / m.name)
        t2 = time.perf_counter()
        line = (f"{m.name}: dataset {t1 - t0:.1f} s, training {t2 - t1:.1f} s, validation loss "
                f"{model.meta['metrics']['validation_unadapted']:.4f} unadapted -> "
                f"{model.meta['metrics']['validation_adapted']:.4f} adapted")
        print(f"companion: {line}", flush=True)
        done.append(line)
    return done
