"""The evaluator's variants (params/eval/variants.yaml) and the Tracker each one builds."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from enum import StrEnum
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict

from companion.config import Gains, Method, TrackerConfig, load_tuned_gains, method_for
from companion.evaluation.oracle import OraclePredictor
from companion.learning.model import Model, load_model
from companion.learning.network import Network
from companion.tracker import Tracker
from companion.trajectory import Trajectory
from mtcommon.data import params_dir
from mtcommon.yamlio import FileError, read_yaml, validated
from sitl.engine import Engine


class PredictorKind(StrEnum):
    """What predicts for a variant's method (params/eval/variants.yaml `predictor`)."""

    NONE = "none"
    MODEL = "model"  # the variant's meta-trained model, adapted in flight
    RANDOM_INIT = "random_init"  # that model's network freshly initialized
    ORACLE = "oracle"  # the simulator itself


class _Variant(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    method: str
    predictor: Literal["none", "model", "random_init", "oracle"] = "none"
    relearn: bool = True
    model: str | dict[str, str] | None = None


class _File(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    variants: dict[str, _Variant]


@dataclass(frozen=True)
class Variant:
    name: str
    method: str
    predictor: PredictorKind
    relearn: bool
    model: str | dict[str, str] | None

    def model_name(self, family: str, fc: str) -> str | None:
        m = self.model
        if isinstance(m, dict):
            if family not in m:
                raise FileError(f"variant {self.name}: no model for fault family {family!r}")
            m = m[family]
        return None if m is None else m.replace("{fc}", fc)


def load_variants(path: str | Path | None = None) -> dict[str, Variant]:
    p = Path(path) if path is not None else params_dir() / "eval" / "variants.yaml"
    data, root = read_yaml(p)
    f = validated(_File, data, p, root, "expected `variants:` mapping names to variants")
    out = {}
    for name, v in f.variants.items():
        needs_model = v.predictor in ("model", "random_init")
        if needs_model != (v.model is not None):
            raise FileError(f"{p}: variant {name}: predictor {v.predictor} "
                            f"{'needs' if needs_model else 'takes no'} model")
        out[name] = Variant(name, v.method, PredictorKind(v.predictor), v.relearn, v.model)
    return out


@dataclass
class Models:
    """Loaded model artifacts, each read once per process."""

    directory: Path = field(default_factory=lambda: params_dir() / "models")
    _cache: dict[str, Model] = field(default_factory=dict)

    def get(self, name: str) -> Model:
        if name not in self._cache:
            self._cache[name] = load_model(self.directory / name)
        return self._cache[name]


def random_init(model: Model, seed: int) -> Model:
    """The same network, normalization and adaptation with freshly initialized weights."""
    net = Network.init(model.net.sizes, model.net.activation, np.random.default_rng(seed))
    return replace(model, net=net)


def variant_method(v: Variant, cfg: TrackerConfig, fc: str, gains: Gains | None = None,
                   tuned: dict[str, dict[str, Gains]] | None = None,
                   estimate: str = "ideal") -> Method:
    """The variant's method with its gains: given, else tuned for (fc, variant) under the
    estimate profile flown (`name@vision`, tuned by `companion tune --estimate vision`), else
    tuned for (fc, variant) on the truth, else default."""
    table = load_tuned_gains() if tuned is None else tuned
    m = method_for(cfg, v.method, fc, gains_key=v.name, tuned=table, estimate=estimate)
    if gains is not None:
        m = m.model_copy(update={"gains": gains})
    if not v.relearn and m.monitor is not None:
        m = m.model_copy(update={"monitor": m.monitor.model_copy(update={"relearn": False})})
    return m


def build_tracker(v: Variant, method: Method, cfg: TrackerConfig, trajectory: Trajectory, *,
                  family: str, fc: str, correct_z: bool, models: Models, engine: Engine,
                  row: int, substeps: int, seed: int) -> Tracker:
    if v.predictor == PredictorKind.ORACLE:
        return Tracker(trajectory, method, cfg, predictor=OraclePredictor(engine, row, substeps),
                       correct_z=correct_z)
    name = v.model_name(family, fc)
    if name is None:
        return Tracker(trajectory, method, cfg, correct_z=correct_z)
    model = models.get(name)
    if v.predictor == PredictorKind.RANDOM_INIT:
        model = random_init(model, seed)
    return Tracker(trajectory, method, cfg, model=model, correct_z=correct_z)
