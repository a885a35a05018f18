"""Gains for every variant, chosen on the tuning set (params/eval/tuning.yaml) with one budget.

Each variant flies every grid point on every tuning flight; the gains with the lowest mean
average path deviation win (a run that leaves the path by more than a metre counts as 1 m).
Test scenarios are never flown here.
"""

from __future__ import annotations

import datetime
import itertools
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from companion.config import Gains, TrackerConfig, load_tracker_config, load_tuned_gains
from companion.evaluation.runs import Flight, fly_variants
from companion.evaluation.variants import Models, Variant, load_variants, variant_method
from companion.learning.training_sets import TrajectorySet
from companion.metrics import path_deviation
from mtcommon.data import data_path, params_dir
from mtcommon.yamlio import locate, read_yaml, validated
from sitl.estimate import parse_estimate
from sitl.faults import fault_from_mapping

DIVERGED_M = 1.0  # a tuning run's average deviation is capped here, so one blow-up cannot swamp
# starts and estimate noise of tuning runs on estimates: the evaluator's seeds are small, so the
# two never share an estimate's noise stream (on the truth, the first version's seed 0 stays)
TUNING_SEED = 1_000_003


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
    p = Path(path) if path is not None else params_dir() / "eval" / "tuning.yaml"
    data, root = read_yaml(p)
    f = validated(_File, data, p, root, "expected the tuning set (trajectories, faults, grid)")
    trajectories = TrajectorySet(data_path(f.trajectories))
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
                 models: Models, estimate: str = "ideal",
                 ) -> tuple[Gains, float, list[tuple[Gains, float]]]:
    """The grid point with the lowest mean average deviation (m) over the tuning flights,
    flown on estimates of `estimate` (the tuning set's own seeds: never the test's)."""
    scores = {i: [] for i in range(len(ts.grid))}  # type: dict[int, list[float]]
    profile = parse_estimate(estimate)
    for flight in ts.flights:
        chosen = [(v, variant_method(v, cfg, fc, gains=g)) for g in ts.grid]
        runs = fly_variants(flight, fc, chosen, cfg=cfg, models=models, runs=ts.runs,
                            seed=0 if profile.ideal else TUNING_SEED, estimate=profile)
        for j, run in enumerate(runs):
            dev = path_deviation(flight.trajectory, run.p)
            avg = float(np.mean(dev)) if np.isfinite(dev).all() else DIVERGED_M
            scores[j // ts.runs].append(min(avg, DIVERGED_M))
    table = [(ts.grid[i], float(np.mean(s))) for i, s in scores.items()]
    best = min(table, key=lambda gs: gs[1])
    return best[0], best[1], table


@dataclass(frozen=True)
class TuneJob:
    fc: str
    variant: str
    tuning_path: str | None
    estimate: str = "ideal"


@dataclass(frozen=True)
class TuneResult:
    fc: str
    variant: str
    gains: Gains
    score_cm: float  # mean average path deviation over the tuning flights, cm
    default_cm: float  # the same for the default gains of params/companion.yaml


def run_tune_job(job: TuneJob) -> TuneResult:
    cfg = load_tracker_config()
    v = load_variants()[job.variant]
    ts = load_tuning_set(job.tuning_path)
    default = cfg.method(v.method).gains
    if default not in ts.grid:
        ts = TuningSet(ts.flights, [*ts.grid, default], ts.runs)
    gains, score, table = tune_variant(v, job.fc, ts, cfg, Models(), job.estimate)
    default_score = next(s for g, s in table if g == default)
    key = job.variant if job.estimate == "ideal" else f"{job.variant}@{job.estimate}"
    return TuneResult(job.fc, key, gains, 100 * score, 100 * default_score)


def tune(fcs: list[str], variants: list[str], *, tuning_path: str | None = None,
         workers: int = 2, progress: bool = True,
         estimates: tuple[str, ...] = ("ideal",)) -> list[TuneResult]:
    """Tune every (FC profile, variant, estimate profile) with gains; one process per job.
    Gains tuned on estimates are kept as `variant@profile`, beside the truth's."""
    jobs = [TuneJob(fc, v, tuning_path, e) for e in estimates for fc in fcs for v in variants]
    results: list[TuneResult] = []
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futures = {pool.submit(run_tune_job, j): j for j in jobs}
        for fut in as_completed(futures):
            r = fut.result()
            results.append(r)
            if progress:
                print(f"  [{len(results)}/{len(jobs)}] {r.fc} {r.variant}: kp {r.gains.kp} "
                      f"ki {r.gains.ki} kd {r.gains.kd} -> {r.score_cm:.2f} cm "
                      f"(defaults {r.default_cm:.2f} cm)", flush=True)
    order = {(j.fc, j.variant if j.estimate == "ideal" else f"{j.variant}@{j.estimate}"): i
             for i, j in enumerate(jobs)}
    return sorted(results, key=lambda r: order[(r.fc, r.variant)])


def write_tuned(results: list[TuneResult], path: Path, ts_path: str, n_flights: int,
                n_grid: int) -> None:
    """Write the tuned gains, keeping the entries of (profile, variant) pairs not re-tuned."""
    kept: dict[tuple[str, str], tuple[Gains, str]] = {}
    if path.exists():
        old = load_tuned_gains(path)
        text = path.read_text().splitlines()
        for fc, table in old.items():
            for variant, g in table.items():
                note = next((ln.split("#", 1)[1].strip() for ln in text
                             if ln.strip().startswith(f"{variant}:") and "#" in ln
                             and _section_of(text, ln) == fc), "")
                kept[(fc, variant)] = (g, note)
    for r in results:
        kept[(r.fc, r.variant)] = (r.gains, f"{r.score_cm:.2f} cm on the tuning set (defaults "
                                            f"{r.default_cm:.2f}), tuned {datetime.date.today()}")
    lines = [
        "# Gains chosen by `companion tune` on the tuning set (training missions and faults only;",
        "# no test scenario is flown). Each (FC profile, variant) flew every grid point on every",
        "# tuning flight; the lowest mean average path deviation won. Regenerate, do not edit.",
        "provenance:",
        f"  tuning_set: {ts_path}",
        f"  flights: {n_flights}",
        f"  grid_points: {n_grid}",
        "gains:",
    ]
    for fc in sorted({fc for fc, _ in kept}):
        lines.append(f"  {fc}:")
        for (f, variant), (g, note) in kept.items():
            if f == fc:
                lines.append(f"    {variant}: {{kp: {g.kp}, ki: {g.ki}, kd: {g.kd}}}   # {note}")
    path.write_text("\n".join(lines) + "\n")


def _section_of(text: list[str], line: str) -> str:
    """The FC profile heading (`  pd:`) above `line` in the tuned-gains file."""
    section = ""
    for ln in text:
        if ln.startswith("  ") and not ln.startswith("    ") and ln.rstrip().endswith(":"):
            section = ln.strip()[:-1]
        if ln == line:
            return section
    return section
