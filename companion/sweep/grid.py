"""A sweep's grid file: fault families with parameters drawn from ranges, missions, FC profiles,
variants and perturbed starts; and the plan it expands to, deterministically, in chunks.

    name: test-families
    seed: 0
    variants: [baseline, paper, no_predictor, best]
    fc: [pd, px4]
    draws: 125             # fault draws per (family, mission); every FC flies the same draws
    starts: 1              # perturbed starts per draw, shared by every variant
    batch: 8               # draws per batched engine (x starts x variants rows)
    families:
      thrust-prop4:
        model_family: thrust         # picks the paper's model (thrust, bias or wind)
        missions: [missions/paper-slalom.yaml]
        faults:
          - {kind: thrust_loss, paper_propeller: 4, efficiency: {uniform: [0.55, 0.8]}}

A parameter is a number, `{uniform: [lo, hi]}`, `{integers: [lo, hi]}` (both ends included) or
`{choice: [a, b, ...]}`. A draw that counts as a training fault (companion.evaluation.holdout) is
rejected and drawn again, so every flown fault is held out like the evaluator's test faults.
"""

from __future__ import annotations

import hashlib
import json
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import numpy.typing as npt
from pydantic import BaseModel, ConfigDict, Field

from companion.evaluation.holdout import SAME_FAULT_TOLERANCE, trained_on
from companion.evaluation.runs import perturbed_starts
from companion.evaluation.variants import load_variants
from companion.mission import Mission, load_mission
from mtcommon.data import data_path
from mtcommon.yamlio import FileError, ParamsError, locate, read_yaml, validated
from sitl.estimate import check_delay, parse_estimate
from sitl.faults import Fault, fault_from_mapping, fault_spec

Array = npt.NDArray[np.float64]
Scalar = float | int | str
MAX_REJECTS = 1000  # redraws of one draw before the ranges are declared all-training


class _Uniform(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    uniform: tuple[float, float]


class _Integers(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    integers: tuple[int, int]


class _Choice(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    choice: list[Scalar] = Field(min_length=1)


Value = Scalar | _Uniform | _Integers | _Choice


class _Family(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    model_family: str | None = None
    missions: list[str] | None = None
    correct_z: bool = True
    faults: list[dict[str, Value]] = Field(min_length=1)


class _Grid(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    name: str = Field(min_length=1)
    seed: int = 0
    variants: list[str] = Field(min_length=1)
    fc: list[str] = Field(default_factory=lambda: ["pd", "px4"], min_length=1)
    missions: list[str] | None = None
    draws: Annotated[int, Field(ge=1)]
    starts: Annotated[int, Field(ge=1)] = 1
    perturb_m: Annotated[float, Field(ge=0.0)] = 0.001
    batch: Annotated[int, Field(ge=1)] = 8
    hold_s: Annotated[float, Field(ge=0.0)] = 1.0
    diverged_cm: Annotated[float, Field(gt=0.0)] = 50.0  # the corridor about the path
    # what the autopilot and the Trackers fly on (sitl/estimate.py): every draw is flown under
    # every profile (an axis, like fc); a drawn delay, if given, replaces each profile's own
    estimates: list[str] = Field(default_factory=lambda: ["ideal"], min_length=1)
    estimate_delay_s: Value | None = None
    holdout_tolerance: Annotated[float, Field(ge=0.0)] = SAME_FAULT_TOLERANCE
    families: dict[str, _Family] = Field(min_length=1)


@dataclass(frozen=True)
class Case:
    """One fault draw flown from one perturbed start (under every variant of the sweep)."""

    draw: int  # the draw's number within its (family, mission)
    start_index: int
    faults: tuple[Fault, ...]
    params: tuple[tuple[str, float], ...]  # the drawn parameters, `f<i>.<name>`
    start: Array  # (3,) m, NED
    seed: int
    estimate_delay_s: float | None = None  # drawn output delay of the estimate, s


@dataclass(frozen=True)
class Chunk:
    """The unit of work: `batch` draws of one (family, mission, FC) in one batched engine."""

    id: str
    family: str
    model_family: str
    correct_z: bool
    mission_name: str
    mission: Mission
    fc: str
    variants: tuple[str, ...]
    cases: tuple[Case, ...]
    hold_s: float
    diverged_cm: float
    estimate: str = "ideal"  # the estimate profile (sitl.estimate.parse_estimate's form)

    @property
    def runs(self) -> int:
        return len(self.cases) * len(self.variants)


@dataclass(frozen=True)
class Plan:
    name: str
    path: Path
    chunks: tuple[Chunk, ...]
    param_columns: tuple[str, ...]
    rejected: int  # draws redrawn because they fell on a training fault
    fingerprint: str  # of everything that decides the rows: a resumed sweep must match it

    @property
    def runs(self) -> int:
        return sum(c.runs for c in self.chunks)


def _stable_key(text: str) -> int:
    return zlib.crc32(text.encode())


def _draw(value: Value, rng: np.random.Generator) -> tuple[Scalar, bool]:
    """The value and whether it was drawn (a range) rather than fixed."""
    if isinstance(value, _Uniform):
        lo, hi = value.uniform
        return float(rng.uniform(lo, hi)), True
    if isinstance(value, _Integers):
        lo, hi = value.integers
        return int(rng.integers(lo, hi + 1)), True
    if isinstance(value, _Choice):
        return value.choice[int(rng.integers(len(value.choice)))], True
    return value, False


def _check_ranges(g: _Grid, path: Path, root: Any) -> None:
    for name, fam in g.families.items():
        for i, spec in enumerate(fam.faults):
            for key, v in spec.items():
                bounds = v.uniform if isinstance(v, _Uniform) else (
                    v.integers if isinstance(v, _Integers) else None)
                if bounds is not None and not bounds[0] <= bounds[1]:
                    raise FileError(f"{locate(path, root, ['families', name, 'faults', i, key])}: "
                                    f"range [{bounds[0]}, {bounds[1]}] is empty")


def _mission(text: str, path: Path, root: Any, where: list[str | int]) -> tuple[str, Mission]:
    p = Path(text)
    if not p.is_absolute():
        # relative to the grid file, else `missions/NAME.yaml` where the locator finds it
        p = path.parent / p if (path.parent / p).exists() else data_path(p)
    if not p.exists():
        raise FileError(f"{locate(path, root, where)}: no mission file {text!r}")
    return p.stem, load_mission(p)


def load_plan(path: str | Path) -> Plan:
    """Read and check a grid file and expand it: every draw made, every fault parsed."""
    p = Path(path)
    data, root = read_yaml(p)
    g = validated(_Grid, data, p, root, "a sweep grid is a mapping with name, variants, draws "
                  "and families")
    _check_ranges(g, p, root)
    known = load_variants()
    for i, v in enumerate(g.variants):
        if v not in known:
            raise FileError(f"{locate(p, root, ['variants', i])}: unknown variant {v!r} "
                            f"(known: {', '.join(known)})")
    for i, fc in enumerate(g.fc):
        if fc not in ("pd", "px4"):
            raise FileError(f"{locate(p, root, ['fc', i])}: FC profile must be pd or px4, got {fc!r}")
    for i, est in enumerate(g.estimates):
        try:
            parse_estimate(est)
        except ParamsError as exc:
            raise FileError(f"{locate(p, root, ['estimates', i])}: {exc}") from None
    chunks: list[Chunk] = []
    columns: list[str] = []
    rejected = 0
    for fam_name, fam in g.families.items():
        missions = fam.missions if fam.missions is not None else g.missions
        where: list[str | int] = (["families", fam_name, "missions"] if fam.missions is not None
                                  else ["missions"])
        if not missions:
            raise FileError(f"{locate(p, root, ['families', fam_name])}: no missions (give "
                            "missions: here or at the top of the grid)")
        for m_index, m_text in enumerate(missions):
            m_name, mission = _mission(m_text, p, root, [*where, m_index])
            rng = np.random.default_rng([g.seed, _stable_key(fam_name), _stable_key(m_name)])
            cases: list[Case] = []
            for draw in range(g.draws):
                faults, params, tries = _draw_faults(fam, fam_name, p, root, rng, g.holdout_tolerance)
                rejected += tries
                for name, _ in params:
                    if name not in columns:
                        columns.append(name)
                seed = g.seed + _stable_key(f"{fam_name}/{m_name}/{draw}") % 1_000_000
                starts = perturbed_starts(mission.trajectory(), g.starts, g.perturb_m, seed)
                delay = _draw_delay(g, p, root, rng)
                if delay is not None and "estimate_delay_s" not in columns:
                    columns.append("estimate_delay_s")
                cases.extend(Case(draw, s, faults, params, starts[s], seed + s, delay)
                             for s in range(g.starts))
            step = g.batch * g.starts
            for est in g.estimates:
                for fc in g.fc:
                    for lo in range(0, len(cases), step):
                        part = tuple(cases[lo:lo + step])
                        tag = "" if g.estimates == ["ideal"] else f"{est}."
                        chunks.append(Chunk(f"{fam_name}.{m_name}.{tag}{fc}.{part[0].draw:05d}",
                                            fam_name, fam.model_family or fam_name, fam.correct_z,
                                            m_name, mission, fc, tuple(g.variants), part, g.hold_s,
                                            g.diverged_cm, est))
    return Plan(g.name, p, tuple(chunks), tuple(columns), rejected, _fingerprint(g, chunks))


def _draw_delay(g: _Grid, path: Path, root: Any, rng: np.random.Generator) -> float | None:
    """A draw's estimate delay (s), or None (each profile's own); drawn after the faults, so a
    grid without one draws the same faults as before the estimate axis existed."""
    if g.estimate_delay_s is None:
        return None
    value, _ = _draw(g.estimate_delay_s, rng)
    try:
        check_delay(float(value), locate(path, root, ["estimate_delay_s"]))
    except (TypeError, ValueError) as exc:
        raise FileError(str(exc)) from None
    return float(value)


def _draw_faults(fam: _Family, fam_name: str, path: Path, root: Any, rng: np.random.Generator,
                 tolerance: float) -> tuple[tuple[Fault, ...], tuple[tuple[str, float], ...], int]:
    for tries in range(MAX_REJECTS):
        faults: list[Fault] = []
        params: list[tuple[str, float]] = []
        for i, spec in enumerate(fam.faults):
            values: dict[str, Any] = {}
            for key, v in spec.items():
                values[key], drawn = _draw(v, rng)
                if drawn and isinstance(values[key], int | float):
                    params.append((f"f{i}.{key}", float(values[key])))
            try:
                faults.append(fault_from_mapping(values, locate(path, root, ["families", fam_name,
                                                                               "faults", i])))
            except ParamsError as exc:
                raise FileError(f"{exc} (drawn: {values})") from None
        if all(trained_on(f, tolerance) is None for f in faults):
            return tuple(faults), tuple(params), tries
    raise FileError(f"{locate(path, root, ['families', fam_name])}: {MAX_REJECTS} draws in a row "
                    "fell on training faults; move the ranges away from the training sets")


def _fingerprint(g: _Grid, chunks: list[Chunk]) -> str:
    doc = {"grid": g.model_dump(mode="json"),
           "chunks": [[c.id, c.mission.model_dump(mode="json"),
                       [[fault_spec(f) for f in case.faults] + case.start.tolist() + [case.seed]
                        + ([] if case.estimate_delay_s is None else [case.estimate_delay_s])
                        for case in c.cases]] for c in chunks]}
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:16]
