"""One chunk of a sweep: its draws under every variant in one batched engine, one row per run.

Runs in a pool process or a Ray worker; everything it needs travels in the Chunk (missions and
faults included), the models and gains come from the installed package's params/.
"""

from __future__ import annotations

import math
from functools import cache
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from companion.config import Method, TrackerConfig, load_tracker_config, load_tuned_gains
from companion.evaluation.runs import Flight, RowSpec, Run, fly_rows
from companion.evaluation.variants import Models, Variant, load_variants, variant_method
from companion.metrics import path_deviation, tracking_error
from companion.sweep.grid import Case, Chunk
from companion.trajectory import Trajectory
from sitl.estimate import estimate_label, parse_estimate
from sitl.faults import fault_spec

Row = dict[str, Any]

# The columns every run has, in order, with their types (the drawn parameters follow, floats).
# step_ms_p99 and relearn_ms_p99 are measured compute times: they differ between two runs of
# the same sweep; every other column is a pure function of the grid.
COLUMNS: dict[str, type] = {
    "sweep": str, "chunk": str, "family": str, "mission": str, "fc": str, "estimate": str,
    "variant": str,
    "draw": int, "start": int, "faults": str,
    "avg_dev_cm": float, "max_dev_cm": float, "final_dev_cm": float, "track_err_cm": float,
    "ratio_to_baseline": float, "diverged": bool, "relearns": int, "fallbacks": int,
    "step_ms_p99": float, "relearn_ms_p99": float,
}
TIMING_COLUMNS = ("step_ms_p99", "relearn_ms_p99")
FINAL_S = 1.0  # the last second (the hold at the end) for final_dev_cm


@cache
def _setup() -> tuple[TrackerConfig, dict[str, Variant], Models, dict[str, Any]]:
    """Per process: the configuration, the variants, the tuned gains and the model cache."""
    return load_tracker_config(), load_variants(), Models(), load_tuned_gains()


def run_chunk(chunk: Chunk, sweep: str, param_columns: tuple[str, ...]) -> list[Row]:
    # One BLAS thread: the parallelism is across chunks (a pool process or a Ray worker per
    # core), and one thread makes the rows independent of how many cores a worker sees.
    with threadpool_limits(limits=1):
        return _run(chunk, sweep, param_columns)


def _run(chunk: Chunk, sweep: str, param_columns: tuple[str, ...]) -> list[Row]:
    cfg, variants, models, tuned = _setup()
    traj = chunk.mission.trajectory()
    obstacles = tuple(chunk.mission.obstacles_ned())
    methods: dict[tuple[str, str], Method] = {}

    def method(v: str, label: str) -> Method:
        """The variant's gains tuned nearest the case's own latency (tuned_key)."""
        if (v, label) not in methods:
            methods[v, label] = variant_method(variants[v], cfg, chunk.fc, tuned=tuned,
                                               estimate=label)
        return methods[v, label]

    profile = parse_estimate(chunk.estimate)
    specs: list[RowSpec] = []
    for case in chunk.cases:
        flight = Flight(chunk.family, traj, case.faults, chunk.model_family, chunk.correct_z,
                        obstacles)
        est = profile if case.estimate_delay_s is None else profile.with_delay(case.estimate_delay_s)
        label = estimate_label(est)
        # the estimate's noise follows the case, so every variant flies the same errors
        specs.extend(RowSpec(flight, variants[v], method(v, label), case.start, case.seed,
                             case.start_index, est, case.seed) for v in chunk.variants)
    runs = fly_rows(specs, chunk.fc, cfg=cfg, models=models, hold_s=chunk.hold_s)
    rows: list[Row] = []
    n_var = len(chunk.variants)
    for c, case in enumerate(chunk.cases):
        mine = runs[c * n_var:(c + 1) * n_var]
        figures = [_metrics(traj, r) for r in mine]
        base_avg = next((m["avg_dev_cm"] for r, m in zip(mine, figures, strict=True)
                         if r.variant == "baseline"), math.nan)
        for run, m in zip(mine, figures, strict=True):
            row: Row = {"sweep": sweep, "chunk": chunk.id, "family": chunk.family,
                        "mission": chunk.mission_name, "fc": chunk.fc,
                        "estimate": chunk.estimate, "variant": run.variant,
                        "draw": case.draw, "start": case.start_index,
                        "faults": ";".join(fault_spec(f) for f in case.faults)}
            row.update(m)
            row["ratio_to_baseline"] = m["avg_dev_cm"] / base_avg if base_avg > 0 else math.nan
            # diverged: blew up, or left the corridor of diverged_cm about the path at any time
            # (not the deviation at the end: the PX4-like profile is still settling from the
            # last turn a second after the mission, 9 cm at the median, with nothing diverging)
            row["diverged"] = bool(not math.isfinite(m["max_dev_cm"])
                                   or m["max_dev_cm"] > chunk.diverged_cm)
            row["relearns"] = len(run.relearn_at)
            row["fallbacks"] = run.fallbacks
            row["step_ms_p99"] = 1e3 * float(np.percentile(run.step_s, 99))
            row["relearn_ms_p99"] = (1e3 * float(np.percentile(run.relearn_s, 99))
                                     if run.relearn_s else math.nan)
            row.update(_params(case, param_columns))
            rows.append(row)
    return rows


def _metrics(traj: Trajectory, run: Run) -> dict[str, float]:
    if not np.all(np.isfinite(run.p)):
        nan = math.nan
        return {"avg_dev_cm": nan, "max_dev_cm": nan, "final_dev_cm": nan, "track_err_cm": nan}
    dev = path_deviation(traj, run.p)
    final = run.t >= run.t[-1] - FINAL_S
    return {"avg_dev_cm": 100 * float(dev.mean()), "max_dev_cm": 100 * float(dev.max()),
            "final_dev_cm": 100 * float(dev[final].mean()),
            "track_err_cm": 100 * float(tracking_error(traj, run.t, run.p).mean())}


def _params(case: Case, columns: tuple[str, ...]) -> Row:
    drawn = dict(case.params)
    if case.estimate_delay_s is not None:
        drawn["estimate_delay_s"] = case.estimate_delay_s
    return {c: drawn.get(c, math.nan) for c in columns}
