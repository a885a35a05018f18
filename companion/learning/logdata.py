"""Datasets from flights a vehicle really flew: the companion's own flight logs and PX4's ULog.

A model meta-trained in our SITL adapts in flight on K samples; a user whose vehicle differs
more than that bridges (another airframe, other gains: PX4's quad, issue 16) fine-tunes it on
their own flights (`companion dataset --from-log ... && companion train --init MODEL`). The
samples are what the vehicle recorded (the estimate it flew on), at the setpoint period:

- a companion flight log (CSV, companion/flight/flightlog.py): one row per control step, with
  the state p(k), v(k) received, the setpoint r(k+1), r_v(k+1) sent and the reference
  p_d(k+1), v_d(k+1); any method's flight serves (the model maps a setpoint to the motion, the
  correction only changes which setpoints were flown). The reference's acceleration a_d(k+1) is
  the central difference of v_d (the log does not hold it); attitude and body rates are not in
  the log (NaN: no feature set reads them).
- a PX4 ULog (.ulg): the Offboard stretches (vehicle_status.nav_state 14) resampled at the
  setpoint period: the estimate (vehicle_local_position) interpolated at each step and the
  trajectory_setpoint in force over the next step. PX4's default logger keeps
  trajectory_setpoint at 5 Hz, too coarse for 20 Hz samples: such a log is refused, saying so
  (log it at full rate: a line `trajectory_setpoint 0` in etc/logging/logger_topics.txt on the
  SD card, or use the companion's log of the same flight).

A flight is cut where a step is missing or a value is not finite, and stretches shorter than
MIN_STEPS are dropped; what was cut is kept in the dataset's meta.json. Each file is read under
the bounds of the file it is (companion.flight.flightlog.MAX_LOG_BYTES,
companion.evaluation.ulog_truth.MAX_ULOG_BYTES).
"""

from __future__ import annotations

import datetime as dt_
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from companion.evaluation.ulog_truth import interp3, ulog_topics
from companion.learning.dataset import FORMAT, PER_SAMPLE, VERSION, Dataset, DatasetError, code_revision

Array = npt.NDArray[np.float64]
MAX_LOGS = 10_000  # files in one dataset
MIN_STEPS = 40  # steps: a stretch shorter than K support samples plus a query is of no use
STEP_TOLERANCE = 0.25  # of a period: a step this far off the period is a missing step
OFFBOARD = 14  # PX4's vehicle_status.nav_state NAVIGATION_STATE_OFFBOARD
MAX_RATE_HZ = 1000.0


@dataclass(frozen=True)
class Stretch:
    """Consecutive steps of one flight at one period (arrays (n, 3) NED m, m/s; t (n,) s)."""

    task: str
    source: str
    t: Array
    p: Array
    v: Array
    sp: Array
    sp_v: Array
    ref_p: Array
    ref_v: Array


def stretches(t: Array, cols: dict[str, Array], dt: float, *, label: tuple[str, str],
              cut: list[str]) -> list[Stretch]:
    """Split the steps where one is missing or a value is not finite; keep the long ones.
    `label`: the task and the source file the steps come from."""
    task, source = label
    finite = np.all([np.isfinite(cols[k]).all(axis=1) for k in ("p", "v", "sp", "sp_v")], axis=0)
    gap = np.abs(np.diff(t) - dt) > STEP_TOLERANCE * dt  # gap[k-1]: a step missing before k
    out: list[Stretch] = []
    run: list[int] = []

    def close() -> None:
        if len(run) >= MIN_STEPS:
            sl = slice(run[0], run[-1] + 1)
            out.append(Stretch(task, source, t[sl], *(cols[n][sl] for n in
                                                      ("p", "v", "sp", "sp_v", "ref_p", "ref_v"))))
        elif run:
            cut.append(f"{source}: {len(run)} steps at t={t[run[0]]:.2f} s dropped "
                       f"(shorter than {MIN_STEPS})")
        run.clear()

    for k in range(len(t)):
        if not finite[k] or (run and gap[k - 1]):
            close()
        if finite[k]:
            run.append(k)
    close()
    return out


def from_flight_log(path: Path, task: str | None, cut: list[str]) -> tuple[float, list[Stretch]]:
    """A companion flight log's steps; its period from the header's rate_hz."""
    from companion.flight.flightlog import read_log  # noqa: PLC0415 - light, but flight-side

    meta, c = read_log(path)
    try:
        rate = float(meta["rate_hz"])
    except (KeyError, ValueError):
        raise DatasetError(f"{path}: the header has no setpoint rate (# rate_hz: ...)") from None
    if not 0.0 < rate <= MAX_RATE_HZ:
        raise DatasetError(f"{path}: rate_hz {rate:g} is not a setpoint rate")
    dt = 1.0 / rate
    vec = {n: np.column_stack([c[f"{n}_{a}"] for a in "xyz"]) for n in ("p", "v", "pd", "vd", "r",
                                                                         "rv")}
    cols = {"p": vec["p"], "v": vec["v"], "sp": vec["r"], "sp_v": vec["rv"],
            "ref_p": vec["pd"], "ref_v": vec["vd"]}
    name = task or f"{meta.get('vehicle', 'vehicle')}/{meta.get('fault', 'unknown')}"
    return dt, stretches(c["t"], cols, dt, label=(name, str(path)), cut=cut)


def from_ulog(path: Path, task: str | None, rate_hz: float,
              cut: list[str]) -> tuple[float, list[Stretch]]:
    """A PX4 ULog's Offboard stretches, resampled at rate_hz."""
    data = ulog_topics(path, ["vehicle_local_position", "trajectory_setpoint", "vehicle_status"])
    lp, ts, st = data["vehicle_local_position"], data["trajectory_setpoint"], data["vehicle_status"]
    t_sp = ts["timestamp"] / 1e6
    dt = 1.0 / rate_hz
    if len(t_sp) < 2 or float(np.median(np.diff(t_sp))) > 1.5 * dt:
        logged = 0.0 if len(t_sp) < 2 else 1.0 / float(np.median(np.diff(t_sp)))
        raise DatasetError(
            f"{path}: trajectory_setpoint logged at {logged:.1f} Hz, under the {rate_hz:g} Hz "
            "of the samples (PX4's default logger profile: log it at full rate, a line "
            "`trajectory_setpoint 0` in etc/logging/logger_topics.txt, or use the companion's "
            "log of the flight)")
    t_lp = lp["timestamp"] / 1e6
    in_offboard = _offboard_spans(st["timestamp"] / 1e6, st["nav_state"])
    name = task or path.stem
    out: list[Stretch] = []
    for a, b in in_offboard:
        t = np.arange(max(a, t_lp[0], t_sp[0]), min(b, t_lp[-1]) - dt, dt)
        if len(t) < MIN_STEPS:
            continue

        # the setpoint in force over the next step: the newest one stamped before t + dt
        j = np.searchsorted(t_sp, t + dt, side="right") - 1
        sp = np.column_stack([ts[f"position[{i}]"][j] for i in range(3)]).astype(np.float64)
        sp_v = np.column_stack([ts[f"velocity[{i}]"][j] for i in range(3)]).astype(np.float64)
        p, v = (interp3(t, t_lp, np.column_stack([lp[k] for k in keys]).astype(np.float64))
                for keys in (("x", "y", "z"), ("vx", "vy", "vz")))
        cols = {"p": p, "v": v, "sp": sp, "sp_v": sp_v, "ref_p": sp, "ref_v": sp_v}
        out += stretches(t, cols, dt, label=(name, f"{path}@{a:.1f}s"), cut=cut)
    if not out:
        cut.append(f"{path}: no Offboard stretch of {MIN_STEPS} steps")
    return dt, out


def _offboard_spans(t: Array, nav_state: Array) -> list[tuple[float, float]]:
    """[start, end) boot times (s) in Offboard, from vehicle_status's changes."""
    spans, start = [], None
    for ti, s in zip(t, nav_state, strict=True):
        if s == OFFBOARD and start is None:
            start = float(ti)
        elif s != OFFBOARD and start is not None:
            spans.append((start, float(ti)))
            start = None
    if start is not None:
        spans.append((start, math.inf))
    return spans


def dataset_from_logs(paths: Sequence[Path], *, name: str, task: str | None = None,
                      rate_hz: float = 20.0) -> Dataset:
    """One dataset from flight logs (.csv) and ULogs (.ulg); a task per vehicle and fault
    (flight logs) or per file (ULogs), or all under `task`."""
    if not paths:
        raise DatasetError("no log given")
    if len(paths) > MAX_LOGS:
        raise DatasetError(f"{len(paths)} logs, more than {MAX_LOGS} in one dataset")
    if not 0.0 < rate_hz <= MAX_RATE_HZ:
        raise DatasetError(f"--rate {rate_hz:g} Hz is not a setpoint rate")
    cut: list[str] = []
    periods: dict[float, str] = {}
    found: list[Stretch] = []
    for path in paths:
        if not path.is_file():
            raise DatasetError(f"{path}: no such file")
        try:
            dt, got = from_ulog(path, task, rate_hz, cut) if path.suffix == ".ulg" else \
                from_flight_log(path, task, cut)
        except ValueError as exc:  # read_log's, named by file and line
            raise DatasetError(str(exc)) from None
        periods.setdefault(round(dt, 9), str(path))
        found += got
    if len(periods) > 1:
        (a, pa), (b, pb) = list(periods.items())[:2]
        raise DatasetError(f"logs at different setpoint periods: {a * 1e3:g} ms ({pa}) and "
                           f"{b * 1e3:g} ms ({pb}); one dataset has one period")
    if not found:
        raise DatasetError(f"no stretch of {MIN_STEPS} steps in {len(paths)} log(s): "
                           + "; ".join(cut[:3]))
    (dt,) = periods
    return _assemble(found, dt, name, [str(p) for p in paths], cut)


def _assemble(found: list[Stretch], dt: float, name: str, sources: list[str],
              cut: list[str]) -> Dataset:
    tasks = sorted({s.task for s in found})
    chunks: dict[str, list[Array]] = {k: [] for k in PER_SAMPLE}
    for s in found:
        n = len(s.t)
        chunks["t"].append(s.t - s.t[0])
        for key in ("p", "v", "sp", "sp_v", "ref_p", "ref_v"):
            chunks[key].append(getattr(s, key))
        chunks["ref_a"].append(np.gradient(s.ref_v, dt, axis=0))  # a_d(k+1), central
        chunks["q"].append(np.full((n, 4), np.nan))
        chunks["w"].append(np.full((n, 3), np.nan))
    arrays = {k: np.concatenate(v) for k, v in chunks.items()}
    lengths = [len(s.t) for s in found]
    arrays["flight_offsets"] = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)
    arrays["flight_task"] = np.array([tasks.index(s.task) for s in found], dtype=np.int64)
    meta = {
        "format": FORMAT, "version": VERSION, "name": name, "dt": dt,
        "setpoint_rate_hz": 1.0 / dt, "vehicle": "from logs", "fc": "from logs",
        "code_revision": code_revision(),
        "created": dt_.datetime.now(dt_.UTC).isoformat(timespec="seconds"),
        "flights": len(found), "simulated_s": float(sum(lengths) * dt),
        "tasks": [{"name": t, "faults": "as flown"} for t in tasks],
        "logs": sources[:100] + ([f"... {len(sources) - 100} more"] if len(sources) > 100 else []),
        "cut": cut[:200],
    }
    return Dataset(arrays, meta)
