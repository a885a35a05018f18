"""params/learning.yaml: the learning hyper-parameters, checked on load."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from companion.learning.network import ACTIVATIONS
from mtcommon.data import params_dir
from mtcommon.yamlio import ParamsError, load_located


@dataclass(frozen=True)
class LearningConfig:
    hidden: tuple[int, ...]
    activation: str
    alpha: float
    beta: float
    inner_steps: int
    adapt_steps: int
    first_order: bool
    meta_batch: int
    support: int
    query: int
    query_span: int
    iterations: int
    grad_clip: float
    first_probability: float
    init: str
    lambda_init: float
    pretrain_iterations: int
    pretrain_batch: int
    pretrain_lr: float
    prune_window: int
    seed: int


def _init(doc: Any, d: dict[str, Any]) -> str:
    value = (d.get("maml") or {}).get("init", "random")
    if value not in ("random", "pretrain"):
        raise ParamsError(f"{doc.where('maml', 'init')}: random or pretrain, got {value!r}")
    return str(value)


MAX_HIDDEN_LAYERS, MAX_WIDTH = 8, 4096


def hidden_problem(hidden: Any) -> str:
    """What is wrong with a list of hidden-layer widths ("" if nothing). An empty list is a
    linear model: the closed-form adaptation then fits the whole map, not only a last layer."""
    if not isinstance(hidden, list) or not all(
            isinstance(h, int) and not isinstance(h, bool) and 0 < h <= MAX_WIDTH for h in hidden):
        return f"expected a list of layer widths (each 1..{MAX_WIDTH}; [] for a linear model)"
    if len(hidden) > MAX_HIDDEN_LAYERS:
        return f"{len(hidden)} hidden layers, more than {MAX_HIDDEN_LAYERS}"
    return ""


def default_path() -> Path:
    return params_dir() / "learning.yaml"


def load_learning_config(path: str | Path | None = None) -> LearningConfig:
    doc = load_located(path or default_path())
    d = doc.data if isinstance(doc.data, dict) else {}

    def get(section: str, key: str, kind: type, lo: float | None = None) -> Any:
        node = d.get(section)
        if not isinstance(node, dict) or key not in node:
            raise ParamsError(f"{doc.path}: missing {section}.{key}")
        value = node[key]
        if kind is bool:
            if not isinstance(value, bool):
                raise ParamsError(f"{doc.where(section, key)}: expected true or false")
            return value
        if isinstance(value, bool) or not isinstance(value, int | float) or (
                kind is int and not float(value).is_integer()):
            raise ParamsError(f"{doc.where(section, key)}: expected a {kind.__name__}, got {value!r}")
        if lo is not None and value < lo:
            raise ParamsError(f"{doc.where(section, key)}: must be >= {lo}, got {value}")
        return kind(value)

    hidden = (d.get("network") or {}).get("hidden")
    problem = hidden_problem(hidden)
    if problem:
        raise ParamsError(f"{doc.where('network', 'hidden')}: {problem}")
    activation = (d.get("network") or {}).get("activation")
    if activation not in ACTIVATIONS:
        raise ParamsError(f"{doc.where('network', 'activation')}: one of {', '.join(ACTIVATIONS)}")
    seed = d.get("seed", 0)
    if not isinstance(seed, int):
        raise ParamsError(f"{doc.where('seed')}: expected a whole number")
    widths = tuple(int(h) for h in hidden) if isinstance(hidden, list) else ()
    return LearningConfig(
        widths, str(activation), get("maml", "alpha", float, 0.0),
        get("maml", "beta", float, 0.0), get("maml", "inner_steps", int, 1),
        get("maml", "adapt_steps", int, 0), get("maml", "first_order", bool),
        get("maml", "meta_batch", int, 1), get("maml", "support", int, 1),
        get("maml", "query", int, 1), get("maml", "query_span", int, 1),
        get("maml", "iterations", int, 1),
        get("maml", "grad_clip", float, 0.0), get("maml", "first_probability", float, 0.0),
        _init(doc, d), get("closed_form", "lambda_init", float, 0.0),
        get("pretrain", "iterations", int, 1), get("pretrain", "batch", int, 1),
        get("pretrain", "lr", float, 0.0), get("prune", "window", int, 1), seed)
