"""Flight logs: one CSV row per control step, with a commented header of what was flown.

File name: `<vehicle>_<mission>_<method>_<fault>.csv`. Header lines start with `# key: value`
(vehicle, mission, method, fault, model, fc_profile, rate_hz, time_scale, frame (NED from
home), home_local_ned_m, started; obstacles:
JSON [[north, east, radius], ...] m; autopilot_t0_s: the autopilot's boot clock (s) when the
mission's clock read 0, absent before its first time stamp; a caller's own, as the demo's
fault_description and fault_onset_s, the onset on the autopilot's boot clock). Columns (SI, NED):

  t            s, mission time of step k (the trajectory's clock)
  wall_s       s, monotonic wall time since the log opened
  p_x..p_z     m, position p(k);   v_x..v_z  m/s, velocity v(k)
  pd_x..pd_z   m, desired p_d(k+1); vd_x..vd_z m/s
  r_x..r_z     m, position setpoint sent r(k+1); rv_x..rv_z m/s, velocity setpoint r_v(k+1)
  pred_x..     m, prediction p~(k+1) (empty without a predictor)
  val_x..      m, validation prediction p~_r(k+1)
  d_x..d_z     m, observed deviation d(k) (closest point minus p(k))
  valid        1/0/empty: s(k), the last validation prediction within delta
  relearn      1 when a relearned model was installed at this step
  fallback     1 when the guard dropped the predicted correction
  phase        collecting, correcting or uncorrected
  step_ms      the Tracker's compute for this step
  late_ms      how late the step started against its deadline
  latency_ms   from the arrival of the telemetry sample used to the setpoint handed to MAVSDK
  age_ms       how old the sample was at the step, autopilot ms (its time stamp against the
               autopilot's clock, companion/flight/clock.py; 0 where unknown)
  fc_time_s    s, the autopilot's boot time the sample was valid at (LOCAL_POSITION_NED's
               time_boot_ms; empty where unknown): the clock a ULog's ground truth is read on
"""

from __future__ import annotations

import csv
import datetime
import json
import math
import time
from pathlib import Path
from typing import IO

import numpy as np
import numpy.typing as npt

from companion.mission import Mission
from companion.tracker import Command

Array = npt.NDArray[np.float64]
VECTORS = ("p", "v", "pd", "vd", "r", "rv", "pred", "val", "d")
MAX_LOG_BYTES = 512 * 1024 * 1024  # a 20 Hz log grows by about 0.5 kB per step
COLUMNS = ["t", "wall_s", *[f"{n}_{a}" for n in VECTORS for a in "xyz"], "valid", "relearn",
           "fallback", "phase", "step_ms", "late_ms", "latency_ms", "age_ms",
           "fc_time_s"]


def log_name(vehicle: str, mission: str, method: str, fault: str) -> str:
    safe = ["".join(ch if ch.isalnum() or ch in "-." else "-" for ch in s)
            for s in (vehicle, mission, method, fault or "none")]
    return "_".join(safe) + ".csv"


def mission_header(mission: Mission, autopilot_t0_s: float | None) -> dict[str, str]:
    """What the figures need beyond the columns: the obstacles, and where mission time 0 is on
    the autopilot's clock (a SITL's fault onset is given on that clock)."""
    header = {"obstacles": json.dumps([[round(float(c[0]), 4), round(float(c[1]), 4), r]
                                       for c, r in mission.obstacles_ned()])}
    if autopilot_t0_s is not None:
        header["autopilot_t0_s"] = f"{autopilot_t0_s:.3f}"
    return header


def header_obstacles(meta: dict[str, str]) -> list[tuple[np.ndarray, float]]:
    """The obstacles a log's header names ((north, east) m, radius m); none in an older log."""
    raw = meta.get("obstacles")
    if raw is None:
        return []
    try:
        return [(np.array(o[:2], dtype=float), float(o[2])) for o in json.loads(raw)]
    except (ValueError, TypeError, IndexError) as exc:
        raise ValueError(f"flight log header `obstacles: {raw}`: expected "
                         f"[[north, east, radius], ...] ({exc})") from None


def header_onset_s(meta: dict[str, str]) -> float | None:
    """The fault's onset on the mission's clock (s; negative: before the mission began), where
    the header gives both the onset and the autopilot's time at mission start; else None."""
    try:
        onset, t0 = meta.get("fault_onset_s"), meta.get("autopilot_t0_s")
        return float(onset) - float(t0) if onset is not None and t0 is not None else None
    except ValueError:
        raise ValueError(f"flight log header: fault_onset_s {meta.get('fault_onset_s')!r} and "
                         f"autopilot_t0_s {meta.get('autopilot_t0_s')!r} must be numbers") from None


class FlightLog:
    """The flight's CSV log, and in memory what the flight's result is computed from (the step
    times, positions and relearns: the result never re-reads the file it wrote)."""

    def __init__(self, path: Path, meta: dict[str, str]) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self._file: IO[str] = path.open("w", newline="")
        for k, v in {**meta, "started": datetime.datetime.now(datetime.UTC).isoformat()}.items():
            self._file.write(f"# {k}: {v}\n")
        self._writer = csv.writer(self._file)
        self._writer.writerow(COLUMNS)
        self._t0 = time.monotonic()
        self.rows = 0
        self.t: list[float] = []  # s, the mission clock of each step
        self.p: list[Array] = []  # m, the position received at each step (NED, mission frame)
        self.relearns = 0  # relearned models installed

    def step(self, cmd: Command, p: Array, v: Array, *, relearned: bool, step_ms: float,
             late_ms: float, latency_ms: float, age_ms: float = 0.0,
             fc_time_s: float | None = None) -> None:
        def vec(a: Array) -> list[str]:
            return ["" if not math.isfinite(x) else f"{x:.5f}" for x in a]

        self._writer.writerow([
            f"{cmd.t:.4f}", f"{time.monotonic() - self._t0:.4f}", *vec(p), *vec(v),
            *vec(cmd.p_d), *vec(cmd.v_d), *vec(cmd.r), *vec(cmd.r_v), *vec(cmd.prediction),
            *vec(cmd.validation), *vec(cmd.d), "" if cmd.valid is None else int(cmd.valid),
            int(relearned), int(cmd.fallback), cmd.phase, f"{step_ms:.3f}", f"{late_ms:.3f}",
            f"{latency_ms:.3f}", f"{age_ms:.1f}", "" if fc_time_s is None else f"{fc_time_s:.3f}"])
        self.rows += 1
        self.t.append(cmd.t)
        self.p.append(np.array(p, dtype=float))
        self.relearns += relearned

    def close(self) -> None:
        self._file.close()


def read_log(path: Path) -> tuple[dict[str, str], dict[str, np.ndarray]]:
    """Header and columns (floats; NaN where empty; phase as strings). A file may come from
    anywhere (a user's logs become a dataset): bounded in size, and every bad row is named by
    its line, as ValueError."""
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise ValueError(f"{path}: cannot read ({exc.strerror or exc})") from None
    if size > MAX_LOG_BYTES:
        raise ValueError(f"{path}: {size} bytes, more than a flight log's {MAX_LOG_BYTES} "
                         "(over 10 h at 20 Hz): refused unread")
    meta: dict[str, str] = {}
    try:
        with path.open(encoding="utf-8") as f:
            lines = f.read().splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: not a readable text file ({exc})") from None
    body: list[tuple[int, str]] = []
    for n, line in enumerate(lines, 1):
        if line.startswith("# "):
            k, _, v = line[2:].partition(": ")
            meta[k] = v
        else:
            body.append((n, line))
    rows = list(csv.reader(line for _, line in body))
    if not rows or rows[0] != COLUMNS:
        raise ValueError(f"{path}: not a companion flight log (unexpected columns)")
    phase = COLUMNS.index("phase")
    values = np.full((len(rows) - 1, len(COLUMNS)), np.nan)
    for i, row in enumerate(rows[1:]):
        line_no = body[i + 1][0]
        if len(row) != len(COLUMNS):
            raise ValueError(f"{path}:{line_no}: {len(row)} fields, expected {len(COLUMNS)} "
                             "(a row cut off?)")
        for j, x in enumerate(row):
            if j != phase and x != "":
                try:
                    values[i, j] = float(x)
                except ValueError:
                    raise ValueError(f"{path}:{line_no}: {COLUMNS[j]} is {x[:40]!r}, not a "
                                     "number") from None
    cols = {name: values[:, j] for j, name in enumerate(COLUMNS) if j != phase}
    cols["phase"] = np.array([r[phase] for r in rows[1:]])
    return meta, cols
