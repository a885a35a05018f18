"""Gains for every variant, chosen on the tuning set (params/eval/tuning.yaml) with one budget.

Each variant flies every grid point on every tuning flight; the gains with the lowest mean
average path deviation win (a run that leaves the path by more than a metre counts as 1 m).
Test scenarios are never flown here.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from companion.config import Gains, TrackerConfig
from companion.evaluation.metrics import path_deviation
from companion.evaluation.runs import Flight, fly_variants
from companion.evaluation.variants import Models, Variant, variant_method
from companion.learning.training_sets import TrajectorySet
from companion.scenarios import repo_root
from companion.yamlfile import locate, read_yaml, validated
from sitl.faults import fault_from_mapping

DIVERGED_M = 1.0  # a tuning run's average deviation is capped here, so one blow-up cannot swamp


class _Fault(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    family: str
    correct_z: bool = True
    faults: list[dict[str, object]]


class _Grid(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    kp: list[float] = Field(min_length=1)
    ki: list[float] = Field(min_length=1)
    kd: list[float] = Field(min_length=1)


class _File(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    trajectories: str
    seed: int
    flights_per_fault: int = Field(ge=1)
    faults: list[_Fault] = Field(min_length=1)
    grid: _Grid
    runs: int = Field(ge=1)


@dataclass(frozen=True)
class TuningSet:
    flights: list[Flight]
    grid: list[Gains]
    runs: int


def load_tuning_set(path: str | Path | None = None) -> TuningSet:
    p = Path(path) if path is not None else repo_root() / "params" / "eval" / "tuning.yaml"
    data, root = read_yaml(p)
    f = validated(_File, data, p, root, "expected the tuning set (trajectories, faults, grid)")
    trajectories = TrajectorySet(repo_root() / f.trajectories)
    rng = np.random.default_rng(f.seed)
    flights = []
    for i, entry in enumerate(f.faults):
        faults = tuple(fault_from_mapping(m, locate(p, root, ["faults", i, "faults", j]))
                       for j, m in enumerate(entry.faults))
        for n in range(f.flights_per_fault):
            plan = trajectories.plans(rng)[0]
            flights.append(Flight(f"tune-{i}-{n}", plan.trajectory, faults, entry.family,
                                  entry.correct_z))
    grid = [Gains(kp=kp, ki=ki, kd=kd)
            for kp, ki, kd in itertools.product(f.grid.kp, f.grid.ki, f.grid.kd)]
    return TuningSet(flights, grid, f.runs)


def tune_variant(v: Variant, fc: str, ts: TuningSet, cfg: TrackerConfig,
                 models: Models) -> tuple[Gains, float, list[tuple[Gains, float]]]:
    """The grid point with the lowest mean average deviation (m) over the tuning flights."""
    scores = {i: [] for i in range(len(ts.grid))}  # type: dict[int, list[float]]
    for flight in ts.flights:
        chosen = [(v, variant_method(v, cfg, fc, gains=g)) for g in ts.grid]
        runs = fly_variants(flight, fc, chosen, cfg=cfg, models=models, runs=ts.runs)
        for j, run in enumerate(runs):
            dev = path_deviation(flight.trajectory, run.p)
            avg = float(np.mean(dev)) if np.isfinite(dev).all() else DIVERGED_M
            scores[j // ts.runs].append(min(avg, DIVERGED_M))
    table = [(ts.grid[i], float(np.mean(s))) for i, s in scores.items()]
    best = min(table, key=lambda gs: gs[1])
    return best[0], best[1], table
