"""`companion eval`: the paper's table and the ablations, from closed-loop runs in the SITL batch mode.

One job per (scenario, FC profile) flies every variant on the same eight perturbed starts; jobs
run in a process pool. A row is the median over the runs (and the worst of them).
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from companion.config import load_tracker_config, load_tuned_gains
from companion.evaluation.runs import Run, fly_variants, scenario_flight
from companion.evaluation.variants import Models, load_variants, variant_method
from companion.metrics import estimate_floor, path_deviation, tracking_error
from companion.scenarios import load_scenarios
from sitl.estimate import estimate_label, parse_estimate
from sitl.faults import Fault
from sitl.fcparams import load_fc, retuned

Array = npt.NDArray[np.float64]
JSON_KEYS = ("scenario", "fc", "estimate", "variant", "avg_dev_cm", "worst_avg_dev_cm", "max_dev_cm",
             "track_err_cm", "relearns", "step_ms_p99", "estimate_floor_cm")


@dataclass(frozen=True)
class Row:
    scenario: str
    fc: str
    variant: str
    avg_dev_cm: float  # median over runs of the mean path deviation (the paper's metric)
    worst_avg_dev_cm: float  # the worst run's mean path deviation
    max_dev_cm: float  # median over runs of the largest path deviation
    track_err_cm: float  # median over runs of the mean |p(t) - p_d(t)|
    relearns: int  # median over runs
    step_ms_p99: float  # Tracker compute per step, all runs, relearning excluded
    relearn_ms_p99: float  # per relearn (NaN: none)
    estimate: str = "ideal"  # the estimate profile flown (estimate_label: vision, mocap@50ms)
    # median over runs of the deviation a perfect tracker of the estimate would fly: the part of
    # the estimate's error across the path (0 on the truth); no variant can go below it
    estimate_floor_cm: float = 0.0

    def json(self) -> dict[str, object]:
        d = asdict(self)
        return {k: d[k] for k in JSON_KEYS}


@dataclass(frozen=True)
class Trace:
    """What the figures need of one run (the first perturbed start of each variant)."""

    scenario: str
    fc: str
    variant: str
    t: Array
    p: Array
    r: Array
    dev: Array
    training_p: Array | None
    desired: Array  # the desired path, densely sampled
    obstacles: tuple[tuple[Array, float], ...]
    faults: tuple[Fault, ...] = ()  # their onsets on the mission's clock (batch mode: t = 0 at start)


@dataclass(frozen=True)
class Job:
    scenarios_path: str | None
    scenario: str
    fc: str
    variants: tuple[str, ...]
    runs: int
    seed: int
    estimate: str = "ideal"
    relearn_delay_steps: int = 0  # 0: in line, before the step's command; 1: as the flight
    # the vehicles' FC gains changed from the profile's (params/fc/ keys): the models and the
    # methods are still the ones made for `fc`
    fc_gains: tuple[tuple[str, float], ...] = ()


def _row(scenario: str, fc: str, variant: str, runs: list[Run], dev: list[Array],
         track: list[Array], estimate: str, floor: list[Array]) -> Row:
    avg = [100 * float(d.mean()) for d in dev]
    steps = np.concatenate([r.step_s for r in runs])
    relearn = [s for r in runs for s in r.relearn_s]
    return Row(scenario, fc, variant, float(np.median(avg)), float(np.max(avg)),
               float(np.median([100 * d.max() for d in dev])),
               float(np.median([100 * e.mean() for e in track])),
               int(np.median([len(r.relearn_at) for r in runs])),
               1e3 * float(np.percentile(steps, 99)),
               1e3 * float(np.percentile(relearn, 99)) if relearn else float("nan"), estimate,
               float(np.median([100 * f.mean() for f in floor])))


def run_job(job: Job) -> tuple[list[Row], list[Trace]]:
    cfg = load_tracker_config()
    variants = load_variants()
    tuned = load_tuned_gains()
    scenario = load_scenarios(job.scenarios_path, names=[job.scenario])[0]
    flight = scenario_flight(scenario)
    chosen = [(variants[v], variant_method(variants[v], cfg, job.fc, tuned=tuned,
                                           estimate=job.estimate)) for v in job.variants]
    runs = fly_variants(flight, job.fc, chosen, cfg=cfg, models=Models(), runs=job.runs,
                        seed=job.seed, estimate=parse_estimate(job.estimate),
                        relearn_delay_steps=job.relearn_delay_steps,
                        autopilot=retuned(load_fc(job.fc), dict(job.fc_gains)) if job.fc_gains
                        else None)
    traj = flight.trajectory
    desired = traj.position(np.linspace(0.0, traj.duration, 400))
    rows, traces = [], []
    for v in job.variants:
        mine = [r for r in runs if r.variant == v]
        dev = [path_deviation(traj, r.p) for r in mine]
        track = [tracking_error(traj, r.t, r.p) for r in mine]
        floor = [estimate_floor(traj, r.p, r.est_err) if r.est_err is not None and r.est_err.any()
                 else np.zeros(1) for r in mine]  # the truth: no floor at all
        rows.append(_row(job.scenario, job.fc, v, mine, dev, track, job.estimate, floor))
        first = mine[0]
        traces.append(Trace(job.scenario, job.fc, v, first.t, first.p, first.r, dev[0],
                            first.training_p, desired, flight.obstacles, flight.faults))
    return rows, traces


def evaluate(*, scenarios_path: str | None = None, scenarios: Sequence[str] | None = None,
             fcs: Sequence[str] = ("pd", "px4"), variants: Sequence[str] | None = None,
             runs: int = 8, seed: int = 0, workers: int | None = None,
             progress: bool = True, estimates: Sequence[str] = ("ideal",),
             relearn_delay_steps: int = 0,
             fc_gains: Mapping[str, float] | None = None) -> tuple[list[Row], list[Trace]]:
    """Every (scenario, FC profile, estimate, variant) row, in a deterministic order; the
    estimate is what the autopilot and the Tracker see (`ideal`: the truth); deviations are
    always measured on the truth. A relearn is installed relearn_delay_steps after it was
    asked (0: at once, in line; 1: as in flight, companion/tracker/driver.py). `fc_gains`
    changes the vehicles' FC gains by their params/fc/ keys, the models and methods unchanged."""
    if relearn_delay_steps < 0:
        raise ValueError(f"relearn delay must be >= 0 steps, got {relearn_delay_steps}")
    changed = tuple(sorted((fc_gains or {}).items()))
    for fc in fcs:  # refused here, before any flight, if a key or a value is wrong
        retuned(load_fc(fc), dict(changed))
    names = [s.name for s in load_scenarios(scenarios_path, names=list(scenarios) if scenarios else None)]
    known = load_variants()
    chosen = tuple(variants) if variants else tuple(known)
    unknown = [v for v in chosen if v not in known]
    if unknown:
        raise ValueError(f"unknown variant {', '.join(unknown)} (known: {', '.join(known)})")
    labels = [estimate_label(parse_estimate(e)) for e in estimates]  # refused here if unknown
    jobs = [Job(scenarios_path, s, fc, chosen, runs, seed, e, relearn_delay_steps, changed)
            for e in labels for s in names for fc in fcs]
    n_workers = workers or min(len(jobs), os.cpu_count() or 1)
    results: list[tuple[list[Row], list[Trace]]] = []
    if n_workers <= 1:
        for i, job in enumerate(jobs):
            results.append(run_job(job))
            _progress(progress, i + 1, len(jobs), job)
    else:
        with ProcessPoolExecutor(max_workers=n_workers) as pool:
            for i, (job, res) in enumerate(zip(jobs, pool.map(run_job, jobs), strict=True)):
                results.append(res)
                _progress(progress, i + 1, len(jobs), job)
    rows = [r for res in results for r in res[0]]
    traces = [t for res in results for t in res[1]]
    return rows, traces


def _progress(on: bool, done: int, total: int, job: Job) -> None:
    if on:
        print(f"  [{done}/{total}] {job.scenario} on {job.fc} ({job.estimate})", flush=True)


def format_table(rows: Sequence[Row]) -> str:
    head = (f"{'scenario':<12} {'fc':<4} {'estimate':<12} {'variant':<13} {'avg cm':>7} {'worst':>7} "
            f"{'max cm':>7} {'track cm':>8} {'relearns':>8} {'step p99 ms':>11} {'relearn p99 ms':>14}"
            f" {'floor cm':>8}")
    lines = [head, "-" * len(head)]
    for r in rows:
        lines.append(f"{r.scenario:<12} {r.fc:<4} {r.estimate:<12} {r.variant:<13} {r.avg_dev_cm:7.2f} "
                     f"{r.worst_avg_dev_cm:7.2f} {r.max_dev_cm:7.2f} {r.track_err_cm:8.2f} "
                     f"{r.relearns:8d} {r.step_ms_p99:11.3f} {r.relearn_ms_p99:14.2f}"
                     f" {r.estimate_floor_cm:8.2f}")
    return "\n".join(lines)


def write_json(rows: Sequence[Row], path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"rows": [r.json() for r in rows]}, indent=1) + "\n")
