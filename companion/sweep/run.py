"""`companion sweep`: a grid's chunks on a local process pool or a Ray cluster, resumable.

The driver alone writes: each finished chunk to DIR/chunks/<id>.<fmt> (atomically), so that an
interrupted sweep, run again with the same command, flies only the chunks it has not got. The
plan's fingerprint is kept in DIR/sweep.json: a changed grid is refused, never mixed in. At the
end the rows go to DIR/runs.<fmt> in the plan's order (whatever order the chunks finished in),
the summary to DIR/summary.md and summary.json, the distributions to DIR/plots/.
"""

from __future__ import annotations

import json
import logging
import multiprocessing
import os
import signal
import socket
import time
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from companion.bounded import BoundError, read_json
from companion.learning.dataset import code_revision
from companion.sweep.grid import Chunk, Plan, load_plan
from companion.sweep.summary import (
    Loss,
    Pair,
    Stat,
    losses,
    paired,
    plot_distributions,
    summarize,
    write_summary,
)
from companion.sweep.table import have_parquet, read_rows, suffix, write_rows
from companion.sweep.work import COLUMNS, run_chunk

Row = dict[str, Any]
Progress = Callable[[str], None]


class SweepError(RuntimeError):
    """The sweep cannot go on as asked (another sweep in DIR, Ray missing or unreachable)."""


@dataclass(frozen=True)
class SweepResult:
    plan: Plan
    out: Path
    table: Path
    rows: list[Row]
    stats: list[Stat]
    pairs: list[Pair]
    resumed: int  # chunks found done in DIR before this call
    flown: int  # chunks flown by this call
    runs_flown: int  # their runs
    seconds: float  # wall time of the flying
    reflown: tuple[str, ...] = ()  # chunks found in DIR but empty or damaged, flown again
    losses: tuple[Loss, ...] = ()  # where a variant did worse than another, by drawn parameter

    @property
    def runs_per_s(self) -> float:
        return self.runs_flown / self.seconds if self.seconds > 0 else 0.0


def columns(plan: Plan) -> tuple[list[str], dict[str, type]]:
    types = dict(COLUMNS) | dict.fromkeys(plan.param_columns, float)
    return list(types), types


def _manifest(plan: Plan, out: Path, fmt: str | None, say: Progress) -> str:
    path = out / "sweep.json"
    code = code_revision()
    if path.exists():
        try:
            m = read_json(path, max_bytes=1 << 20, max_depth=8)
        except BoundError as exc:
            raise SweepError(f"{exc}: not a sweep's manifest (give another --out)") from None
        if not isinstance(m, dict):
            raise SweepError(f"{path}: not a sweep's manifest (give another --out)")
        if m.get("fingerprint") != plan.fingerprint:
            raise SweepError(f"{out} holds another sweep ({m.get('name')!r}, grid {m.get('grid')}, "
                             "or the same grid since changed): give another --out, or delete it")
        if fmt is not None and fmt != m["format"]:
            raise SweepError(f"{out} was started with --format {m['format']}; resume it with that")
        if m.get("code") != code:  # a commit need not touch the flight code: say it, go on
            say(f"note: {out} was started at code revision {m.get('code')}, this is {code}: "
                "if the Tracker, models or gains changed since, its rows mix both")
        return str(m["format"])
    chosen = fmt or ("parquet" if have_parquet() else "csv")
    suffix(chosen)
    out.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"name": plan.name, "grid": str(plan.path), "fingerprint":
                                plan.fingerprint, "format": chosen, "chunks": len(plan.chunks),
                                "runs": plan.runs, "code": code}, indent=1) + "\n")
    return chosen


def sweep(grid: str | Path, out: str | Path, *, workers: int | None = None,
          ray_address: str | None = None, fmt: str | None = None, plots: bool = True,
          progress: Progress | None = print) -> SweepResult:
    """Fly every chunk of the grid not already in `out`, then write the table and the summary.

    ray_address: None for the local process pool; "local" to start a Ray instance for this sweep
    on this machine (workers CPUs); anything else is handed to ray.init(address=...), e.g.
    "auto" or "ray://head:10001".
    """
    plan = load_plan(grid)
    out_dir = Path(out)
    say = progress or (lambda _: None)
    fmt = _manifest(plan, out_dir, fmt, say)
    ext = suffix(fmt)
    names, types = columns(plan)
    chunk_dir = out_dir / "chunks"
    todo, bad = [], []
    for c in plan.chunks:
        path = chunk_dir / f"{c.id}{ext}"
        why = chunk_problem(path, c, names, types) if path.exists() else "missing"
        if why != "missing" and why is not None:
            bad.append(c.id)
            say(f"chunk {path}: {why}: flying it again")
        if why is not None:
            todo.append(c)
    resumed = len(plan.chunks) - len(todo)
    n_workers = max(1, workers or os.cpu_count() or 1)
    engine = "Ray" if ray_address else (f"{n_workers} processes" if n_workers > 1 else "1 process")
    say(f"sweep {plan.name}: {len(plan.chunks)} chunks, {plan.runs} runs "
        f"({plan.rejected} draws redrawn off training faults) on {engine}"
        + (f"; resuming, {resumed} chunks already done" if resumed else ""))
    start = time.perf_counter()
    done = runs_flown = 0
    runner = _ray if ray_address else (_pool if n_workers > 1 else _inline)
    for chunk, rows in runner(todo, plan, n_workers, ray_address):
        write_rows(rows, names, types, chunk_dir / f"{chunk.id}{ext}")
        done += 1
        runs_flown += len(rows)
        say(f"  [{resumed + done}/{len(plan.chunks)}] {chunk.id}: {len(rows)} runs, "
            f"{time.perf_counter() - start:.1f} s")
    seconds = time.perf_counter() - start
    rows = [r for c in plan.chunks for r in read_rows(chunk_dir / f"{c.id}{ext}", types)]
    table = out_dir / f"runs{ext}"
    write_rows(rows, names, types, table)
    stats, pairs, found = summarize(rows), paired(rows), tuple(losses(rows, plan.param_columns))
    write_summary(stats, pairs, f"Sweep {plan.name}: {len(rows)} runs", out_dir, found)
    if plots:
        plot_distributions(rows, out_dir / "plots")
    return SweepResult(plan, out_dir, table, rows, stats, pairs, resumed, done, runs_flown,
                       seconds, tuple(bad), found)


def chunk_problem(path: Path, chunk: Chunk, names: list[str], types: dict[str, type]) -> str | None:
    """Why a chunk file found on resume cannot be trusted (None: it can). A chunk is written
    atomically, but a disk that filled, a copy cut short or a hand edit can still leave one
    empty, truncated or from elsewhere: it must hold this chunk's runs, with these columns."""
    try:
        rows = read_rows(path, types)
    except Exception as exc:  # whatever a damaged CSV or Parquet file raises: fly it again
        return f"unreadable ({type(exc).__name__}: {str(exc).removeprefix(f'{path}: ')[:120]})"
    if not rows:
        return "empty"
    got = list(rows[0])
    if got != names:
        missing, extra = sorted(set(names) - set(got)), sorted(set(got) - set(names))
        return f"columns differ (missing {missing[:3]}, unexpected {extra[:3]})"
    if len(rows) != chunk.runs:
        return f"{len(rows)} rows, {chunk.runs} expected"
    if any(r["chunk"] != chunk.id for r in rows):
        return "rows of another chunk"
    return None


Results = Iterator[tuple[Chunk, list[Row]]]


def _probe(address: str | None, timeout_s: float = 5.0) -> None:
    """A HOST:PORT (or ray://HOST:PORT) that nothing listens on fails here, in seconds: ray.init
    itself keeps retrying an unreachable head for minutes."""
    host, sep, port = (address or "").removeprefix("ray://").rpartition(":")
    if not sep or not port.isdigit():
        return  # "auto" and the like: Ray finds the cluster itself
    try:
        socket.create_connection((host or "127.0.0.1", int(port)), timeout=timeout_s).close()
    except OSError as exc:
        raise SweepError(f"cannot reach the Ray cluster at {address}: {exc.strerror or exc}") from None


def _inline(todo: list[Chunk], plan: Plan, _workers: int, _address: str | None) -> Results:
    for c in todo:
        yield c, run_chunk(c, plan.name, plan.param_columns)


def _worker_signals() -> None:
    # Ctrl-C reaches the whole process group: the driver alone handles it, and ends the workers
    # (SIGTERM back to its default: the driver's handler, inherited at the fork, raises).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _pool(todo: list[Chunk], plan: Plan, workers: int, _address: str | None) -> Results:
    pool = ProcessPoolExecutor(max_workers=workers, initializer=_worker_signals)
    pending: dict[Future[list[Row]], Chunk] = {}
    try:
        pending = {pool.submit(run_chunk, c, plan.name, plan.param_columns): c for c in todo}
        while pending:
            finished, _ = wait(pending, return_when=FIRST_COMPLETED)
            for f in finished:
                yield pending.pop(f), f.result()
    finally:
        pool.shutdown(wait=not pending, cancel_futures=True)
        if pending:  # interrupted or failed: the chunks in flight are lost either way
            for p in multiprocessing.active_children():
                p.terminate()


def _ray(todo: list[Chunk], plan: Plan, workers: int, address: str | None) -> Results:
    try:
        import ray  # noqa: PLC0415 - optional: pip install 'meta-tracking[sweep]'
    except ImportError:
        raise SweepError("--ray needs Ray: pip install 'meta-tracking[sweep]'") from None
    if address != "local":
        _probe(address)
    try:
        if address == "local":
            ray.init(num_cpus=workers, include_dashboard=False, logging_level=logging.WARNING)
        else:
            ray.init(address=address, logging_level=logging.WARNING)
    except (ConnectionError, RuntimeError, ValueError) as exc:
        raise SweepError(f"cannot reach the Ray cluster at {address!r}: {exc}") from None
    pending: dict[Any, Chunk] = {}
    try:
        remote = ray.remote(num_cpus=1)(run_chunk)
        pending = {remote.remote(c, plan.name, plan.param_columns): c for c in todo}
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                yield pending.pop(ref), ray.get(ref)
    finally:
        for ref in pending:
            ray.cancel(ref, force=True)
        ray.shutdown()
