"""A model artifact: network weights as plain arrays, JSON metadata, validated on load.

Layout of a model directory (`params/models/NAME/`):
  model.json   format, version, feature set, layer sizes, activation, adaptation, dt,
               training provenance (dataset, tasks and faults, FC profile, metrics, seed)
  weights.npz  W0, b0, W1, b1, ..., x_mean, x_std, y_mean, y_std (float64)

An artifact comes from outside (a download, a colleague): everything in it is bounded before
it is used. model.json at most MAX_META_BYTES and MAX_META_DEPTH deep; at most MAX_LAYERS
layers of at most MAX_WIDTH units; weights.npz refused from its zip directory, before anything
is inflated, if its members would inflate past MAX_WEIGHTS_BYTES (a zip bomb) or by more than
MAX_RATIO; adaptation settings within the ranges of `Adaptation` (an absurd `steps`
would stall every relearn).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, cast

import numpy as np
import numpy.typing as npt

from companion.bounded import BoundError, check_zip, read_json
from companion.learning.features import FeatureSet, feature_set
from companion.learning.network import ACTIVATIONS, Network

Array = npt.NDArray[np.float64]
FORMAT = "meta-tracking-model"
VERSION = 1
ADAPTATIONS = ("gradient", "closed_form")
MAX_META_BYTES = 8 * 1024 * 1024  # shipped: 125 kB (the training provenance)
MAX_META_DEPTH = 32
MAX_LAYERS = 16  # layer sizes, inputs and outputs included; shipped: 4
MAX_WIDTH = 4096  # units per layer; shipped: 40
MAX_WEIGHTS_BYTES = 64 * 1024 * 1024  # inflated, all members; shipped: 24 kB
MAX_RATIO = 50.0  # inflation of a weights member over 1 MiB: np.savez stores (ratio 1)
MAX_STEPS = 1000  # gradient adaptation steps per relearn; shipped: 10
ALPHA_RANGE = (0.0, 1.0)  # SGD step size, standardized units: (lo, hi]
LAMBDA_RANGE = (0.0, 1e9)  # ridge regularization: (lo, hi]


class ModelError(ValueError):
    """A model artifact is missing, corrupt or does not fit how it is being used."""


@dataclass(frozen=True)
class Adaptation:
    mode: str = "gradient"  # "gradient" (the paper: SGD steps) or "closed_form" (ridge)
    alpha: float = 0.01  # step size, standardized units
    steps: int = 10
    ridge_lambda: float = 1.0

    def __post_init__(self) -> None:
        """The ranges every adaptation is held to, wherever it comes from (an artifact, a
        variant, training): outside them a relearn could stall the loop or diverge."""
        if self.mode not in ADAPTATIONS:
            raise ValueError(f"unknown adaptation mode {self.mode!r} (known: "
                             f"{', '.join(ADAPTATIONS)})")
        if not _number(self.alpha) or not ALPHA_RANGE[0] < self.alpha <= ALPHA_RANGE[1]:
            raise ValueError(f"adaptation alpha must be a number in ({ALPHA_RANGE[0]:g}, "
                             f"{ALPHA_RANGE[1]:g}], got {self.alpha!r}")
        if (isinstance(self.steps, bool) or not isinstance(self.steps, int)
                or not 0 <= self.steps <= MAX_STEPS):
            raise ValueError(f"adaptation steps must be a whole number in [0, {MAX_STEPS}], "
                             f"got {self.steps!r}")
        if not _number(self.ridge_lambda) or not (
                LAMBDA_RANGE[0] < self.ridge_lambda <= LAMBDA_RANGE[1]):
            raise ValueError(f"adaptation lambda must be a number in ({LAMBDA_RANGE[0]:g}, "
                             f"{LAMBDA_RANGE[1]:g}], got {self.ridge_lambda!r}")


def _number(x: object) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


@dataclass(frozen=True)
class Model:
    """A trained predictor: raw features in, raw targets out (normalization inside)."""

    features: FeatureSet
    net: Network
    x_mean: Array
    x_std: Array
    y_mean: Array
    y_std: Array
    dt: float  # s, the setpoint period the model was trained at
    adaptation: Adaptation = field(default_factory=Adaptation)
    meta: dict[str, Any] = field(default_factory=dict)

    def normalize(self, x: Array) -> Array:
        return (x - self.x_mean) / self.x_std

    def predict(self, x: Array) -> Array:
        """(N, n_in) raw features -> (N, n_out) raw targets."""
        return self.net.forward(self.normalize(x)) * self.y_std + self.y_mean

    def adapt(self, x: Array, y: Array, mode: str | None = None) -> Model:
        """A copy adapted to (x, y) by this model's adaptation (or `mode`)."""
        a = self.adaptation
        xn, yn = self.normalize(x), (y - self.y_mean) / self.y_std
        use = mode or a.mode
        if use == "gradient":
            net = self.net.sgd(xn, yn, a.alpha, a.steps)
        elif use == "closed_form":
            net = self.net.ridge_last_layer(xn, yn, a.ridge_lambda)
        else:
            raise ValueError(f"unknown adaptation mode {use!r}")
        return replace(self, net=net)

    def with_adaptation(self, **changes: Any) -> Model:
        return replace(self, adaptation=replace(self.adaptation, **changes))

    # ------------------------------------------------------------------ files
    def save(self, directory: str | Path) -> Path:
        d = Path(directory)
        d.mkdir(parents=True, exist_ok=True)
        arrays: dict[str, Array] = {}
        for i, (w, b) in enumerate(zip(self.net.weights, self.net.biases, strict=True)):
            arrays[f"W{i}"], arrays[f"b{i}"] = w, b
        arrays.update(x_mean=self.x_mean, x_std=self.x_std, y_mean=self.y_mean, y_std=self.y_std)
        np.savez(d / "weights.npz", **cast(dict[str, Any], arrays))
        meta = {
            "format": FORMAT, "version": VERSION, "feature_set": self.features.name,
            "inputs": list(self.features.inputs), "outputs": list(self.features.outputs),
            "layers": list(self.net.sizes), "activation": self.net.activation, "dt": self.dt,
            "adaptation": {"mode": self.adaptation.mode, "alpha": self.adaptation.alpha,
                           "steps": self.adaptation.steps,
                           "lambda": self.adaptation.ridge_lambda},
            **{k: v for k, v in self.meta.items() if k not in _RESERVED},
        }
        (d / "model.json").write_text(json.dumps(meta, indent=2, default=_jsonable) + "\n")
        return d


_RESERVED = {"format", "version", "feature_set", "inputs", "outputs", "layers", "activation",
             "dt", "adaptation"}


def _jsonable(o: object) -> object:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    raise TypeError(f"not JSON serializable: {type(o).__name__}")


def load_model(directory: str | Path, *, feature_set_name: str | None = None,
               dt: float | None = None) -> Model:
    """Load and check an artifact; refuse anything that does not fit, saying what and where."""
    d = Path(directory)
    meta_path, weights_path = d / "model.json", d / "weights.npz"
    for p in (meta_path, weights_path):
        if not p.is_file():
            raise ModelError(f"{d}: missing {p.name} (not a model directory?)")
    try:
        meta = read_json(meta_path, max_bytes=MAX_META_BYTES, max_depth=MAX_META_DEPTH)
    except BoundError as exc:
        raise ModelError(str(exc)) from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise ModelError(f"{meta_path}: not a {FORMAT} file")
    if meta.get("version") != VERSION:
        raise ModelError(f"{meta_path}: unknown version {meta.get('version')!r} (this build reads "
                         f"version {VERSION})")
    try:
        fs = feature_set(str(meta.get("feature_set")))
    except ValueError as exc:
        raise ModelError(f"{meta_path}: {exc}") from None
    if list(fs.inputs) != meta.get("inputs") or list(fs.outputs) != meta.get("outputs"):
        raise ModelError(f"{meta_path}: inputs/outputs {meta.get('inputs')} -> "
                         f"{meta.get('outputs')} do not match feature set {fs.name!r}")
    if feature_set_name is not None and fs.name != feature_set_name:
        raise ModelError(f"{d}: model uses feature set {fs.name!r}, {feature_set_name!r} needed")
    activation = meta.get("activation")
    if activation not in ACTIVATIONS:
        raise ModelError(f"{meta_path}: unknown activation {activation!r}")
    layers = meta.get("layers")
    if (not isinstance(layers, list) or not 2 <= len(layers) <= MAX_LAYERS
            or layers[0] != fs.n_in or layers[-1] != fs.n_out
            or not all(isinstance(n, int) and 0 < n <= MAX_WIDTH for n in layers)):
        raise ModelError(f"{meta_path}: layers {str(layers)[:80]} do not fit {fs.n_in} inputs "
                         f"and {fs.n_out} outputs in at most {MAX_LAYERS} layers of at most "
                         f"{MAX_WIDTH} units")
    model_dt = meta.get("dt")
    if not isinstance(model_dt, int | float) or not 0 < model_dt < 1:
        raise ModelError(f"{meta_path}: dt {model_dt!r} is not a setpoint period in seconds")
    if dt is not None and abs(model_dt - dt) > 1e-9:
        raise ModelError(f"{d}: trained at a {model_dt} s setpoint period, asked to fly at {dt} s")
    adaptation = _adaptation(meta.get("adaptation"), meta_path)
    try:
        check_zip(weights_path, max_total_bytes=MAX_WEIGHTS_BYTES, max_ratio=MAX_RATIO,
                  max_members=2 * MAX_LAYERS + 4)
    except BoundError as exc:
        raise ModelError(str(exc)) from None
    try:
        with np.load(weights_path, allow_pickle=False) as z:
            arrays = {k: np.asarray(z[k], dtype=np.float64) for k in z.files}
    except Exception as exc:  # numpy raises many kinds on a damaged zip
        raise ModelError(f"{weights_path}: cannot read: {exc}") from None
    n_layers = len(layers) - 1
    ws, bs = [], []
    for i in range(n_layers):
        for name, shape in ((f"W{i}", (layers[i], layers[i + 1])), (f"b{i}", (layers[i + 1],))):
            a = arrays.get(name)
            if a is None:
                raise ModelError(f"{weights_path}: missing array {name}")
            if a.shape != shape:
                raise ModelError(f"{weights_path}: {name} has shape {a.shape}, expected {shape}")
            if not np.isfinite(a).all():
                raise ModelError(f"{weights_path}: {name} holds NaN or infinite weights")
        ws.append(arrays[f"W{i}"])
        bs.append(arrays[f"b{i}"])
    norm = {}
    for name, size in (("x_mean", fs.n_in), ("x_std", fs.n_in), ("y_mean", fs.n_out),
                       ("y_std", fs.n_out)):
        a = arrays.get(name)
        if a is None or a.shape != (size,) or not np.isfinite(a).all():
            raise ModelError(f"{weights_path}: normalization {name} missing, misshapen or not finite")
        if name.endswith("std") and (a <= 0).any():
            raise ModelError(f"{weights_path}: normalization {name} has non-positive entries")
        norm[name] = a
    extra = {k: v for k, v in meta.items() if k not in _RESERVED}
    return Model(fs, Network(tuple(ws), tuple(bs), activation), norm["x_mean"], norm["x_std"],
                 norm["y_mean"], norm["y_std"], float(model_dt), adaptation, extra)


def _adaptation(raw: object, where: Path) -> Adaptation:
    if not isinstance(raw, dict):
        raise ModelError(f"{where}: adaptation must be an object")
    try:
        a = Adaptation(raw.get("mode"), raw.get("alpha"), raw.get("steps"), raw.get("lambda"))  # type: ignore[arg-type]
    except ValueError as exc:
        raise ModelError(f"{where}: {exc}") from None
    return replace(a, alpha=float(a.alpha), ridge_lambda=float(a.ridge_lambda))
