"""A companion flight scored on PX4's ground truth: the ULog's `vehicle_local_position_groundtruth`.

On PX4 the companion sees EKF2's estimate, never the truth, and its own log holds what it saw.
PX4 SIH logs the truth beside the estimate (`vehicle_local_position`). The companion's log and
the ULog are aligned in time by the estimate both hold (the companion's positions are the ULog's
estimate, from home, a link's latency later), then the truth, moved to the frame from home (the
truth at rest before take-off), is scored against the mission's path as the evaluator scores.
Offline stage: needs pyulog (`pip install '.[px4]'`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from companion.metrics import path_deviation
from companion.trajectory import Trajectory

Array = npt.NDArray[np.float64]
MAX_LAG_S = 120.0  # s: the companion's log opens well within this of the ULog's data
# m: the same estimate seen a link's latency later differs by a few cm along a fast path
MAX_ALIGN_RMS_M = 0.15


class UlogError(ValueError):
    """A ULog without what scoring needs, or a flight log that does not match it."""


@dataclass(frozen=True)
class UlogTrack:
    """The estimate and the truth in PX4's local NED frames (m), at PX4 boot time (s)."""

    t_est: Array
    est: Array  # (N, 3), EKF2's local frame (its origin at the first fix)
    t_truth: Array
    truth: Array  # (M, 3), SIH's frame (its origin where the vehicle started)
    # the estimate and the truth in one local frame (our SITL's truth log). PX4 SIH's are two:
    # EKF2's origin lies where it had its first fix, decimetres from SIH's
    shared_frame: bool = False


@dataclass(frozen=True)
class TruthScore:
    """The flight's path deviation on the truth (cm), and how far the estimate was from it."""

    avg_dev_cm: float
    max_dev_cm: float
    est_error_p50_cm: float  # |estimate - truth|, both from home, over the mission
    est_error_max_cm: float
    climbed_m: float  # the truth's highest point above its rest: a phantom take-off shows ~0
    lag_s: float  # the companion's clock minus the autopilot's boot clock, best aligned
    align_rms_cm: float  # the companion's positions against the ULog's estimate, aligned
    # The truth from the estimated home rather than from the truth at rest: the frame the
    # evaluator scores in (its missions start at the local origin, with no home estimate), so
    # the home estimate's own error is taken out. The companion flies the mission from the home
    # it estimated at arming, off the true take-off point by the estimate's error then (1-3 cm
    # under `vision`); `avg_dev_cm` keeps it, as the vehicle's user sees it. Exact on our SITL,
    # whose local frame is the truth's. NaN on PX4 SIH: there the estimated home lies in EKF2's
    # frame, decimetres from SIH's, and the home estimate's error is not separable from that
    # offset (subtracting the home from SIH's truth put 37-52 cm into every flight's figure)
    avg_dev_from_home_cm: float = float("nan")


def load_track(path: Path) -> UlogTrack:
    """The estimate and the truth from a PX4 ULog (.ulg) or our SITL's `--truth-log` (.csv)."""
    return load_truth_csv(path) if path.suffix == ".csv" else load_ulog(path)


def load_truth_csv(path: Path) -> UlogTrack:
    """Our SITL's truth log (sitl/mavlink/truthlog.py)."""
    try:
        rows = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except (OSError, ValueError) as exc:
        raise UlogError(f"{path}: not a readable truth log ({exc})") from None
    if rows.shape[1] != 7 or len(rows) < 2:
        raise UlogError(f"{path}: expected 7 columns and rows, got {rows.shape}")
    return UlogTrack(rows[:, 0], rows[:, 1:4], rows[:, 0], rows[:, 4:7], shared_frame=True)


MAX_ULOG_BYTES = 2 * 1024**3  # a ULog of a long flight at PX4's default profile is ~100 MB


def ulog_topics(path: Path, topics: list[str], hint: str = "") -> dict[str, dict[str, Array]]:
    """The first instance of each topic of a ULog (pyulog), bounded in size; UlogError naming
    the file for anything missing or unreadable (`hint` follows a missing topic's name)."""
    try:
        from pyulog import ULog  # noqa: PLC0415 - the offline stage's optional dependency
    except ImportError as exc:
        raise UlogError("reading a ULog needs pyulog: pip install '.[px4]'") from exc
    size = path.stat().st_size
    if size > MAX_ULOG_BYTES:
        raise UlogError(f"{path}: {size} bytes, more than {MAX_ULOG_BYTES}: refused unread")
    try:
        ulog = ULog(str(path), topics)
    except Exception as exc:  # pyulog raises plain exceptions on a truncated or foreign file
        raise UlogError(f"{path}: not a readable ULog ({exc})") from None
    data = {d.name: d.data for d in ulog.data_list if d.multi_id == 0}
    missing = [t for t in topics if t not in data]
    if missing:
        raise UlogError(f"{path}: no {', '.join(missing)} logged{hint}")
    return data


def load_ulog(path: Path) -> UlogTrack:
    topics = ["vehicle_local_position", "vehicle_local_position_groundtruth"]
    data = ulog_topics(path, topics, " (PX4 SIH logs the ground truth; a real vehicle's log "
                       "has none)")

    def series(name: str) -> tuple[Array, Array]:
        d = data[name]
        return (np.asarray(d["timestamp"], float) / 1e6,
                np.stack([np.asarray(d[a], float) for a in "xyz"], axis=1))

    t_est, est = series(topics[0])
    t_truth, truth = series(topics[1])
    return UlogTrack(t_est, est, t_truth, truth)


def interp3(t: Array, ts: Array, xs: Array) -> Array:
    """(N, 3) samples xs at times ts, linearly interpolated at times t."""
    return np.stack([np.interp(t, ts, xs[:, j]) for j in range(3)], axis=1)


def align(track: UlogTrack, clock_s: Array, p: Array, home: Array) -> tuple[float, float]:
    """The offset (s) such that the ULog's estimate at clock_s - offset, from home, matches the
    companion's positions p best (least squares; coarse 50 ms grid, then 5 ms), and the RMS
    residual there (m)."""
    est = track.est - home
    span = track.t_est[-1] - track.t_est[0]
    if span <= clock_s[-1] - clock_s[0]:
        raise UlogError("the ULog is shorter than the flight log: not the same flight")

    def cost(offsets: Array) -> Array:
        out = np.empty(len(offsets))
        for i, off in enumerate(offsets):
            out[i] = np.mean(np.sum((interp3(clock_s - off, track.t_est, est) - p) ** 2, axis=1))
        return out

    lo, hi = clock_s[0] - track.t_est[-1], clock_s[0] - track.t_est[0]
    coarse = np.arange(max(lo, -MAX_LAG_S - span), hi, 0.05)
    best = coarse[int(np.argmin(cost(coarse)))]
    fine = np.arange(best - 0.06, best + 0.06, 0.005)
    costs = cost(fine)
    i = int(np.argmin(costs))
    return float(fine[i]), float(np.sqrt(costs[i]))


def score_on_truth(track: UlogTrack, traj: Trajectory, clock_s: Array, p: Array,
                   home: Array) -> TruthScore:
    """The companion's mission rows scored on the truth: p from home, at clock_s (the log's
    wall_s times its time_scale: the autopilot's seconds, whose origin alignment finds)."""
    ok = np.isfinite(p).all(axis=1)
    clock_s, p = clock_s[ok], p[ok]
    if len(p) < 10:
        raise UlogError(f"{len(p)} usable rows in the flight log: nothing to score")
    lag, rms = align(track, clock_s, p, home)
    if rms > MAX_ALIGN_RMS_M:
        raise UlogError(f"the flight log matches the ULog's estimate only to {100 * rms:.0f} cm "
                        "RMS at best: not the same flight")
    rest = track.truth[0]  # SIH starts at rest on the ground, before any arming
    at = interp3(clock_s - lag, track.t_truth, track.truth)  # SIH's frame
    truth = at - rest
    est = interp3(clock_s - lag, track.t_est, track.est) - home
    dev = path_deviation(traj, truth)
    from_home = (100 * float(path_deviation(traj, at - home).mean()) if track.shared_frame
                 else float("nan"))
    err = np.linalg.norm(est - truth, axis=1)
    climbed = float(-(track.truth[:, 2] - rest[2]).min())
    return TruthScore(100 * float(dev.mean()), 100 * float(dev.max()),
                      100 * float(np.median(err)), 100 * float(err.max()), climbed, lag,
                      100 * rms, from_home)


def newest_ulog(log_dir: Path) -> Path:
    """The newest .ulg under a PX4 instance's log folder (PX4 writes log/<date>/<time>.ulg)."""
    logs = sorted(log_dir.rglob("*.ulg"), key=lambda f: f.stat().st_mtime)
    if not logs:
        raise UlogError(f"no .ulg under {log_dir}")
    return logs[-1]
