"""An estimate profile measured from PX4 SIH's ULogs: EKF2's estimate against SIH's ground truth.

Per axis group (position_xy, position_z, velocity_xy, velocity_z, attitude), over the airborne
part of a flight: the error's correlated part (its rms, and the lag at which its
autocorrelation falls to 1/e: the Gauss-Markov sigma and time constant of
params/estimates/*.yaml) and its white part (the rest about a 0.2 s running mean). Position
errors are taken from the error at arming, which is the estimator's origin error (`origin_sigma`
stands for that); a stationary process's difference from its value at one instant has sqrt(2)
its sigma, so the position groups' sigma is that rms over sqrt(2): our SITL's estimate, whose
errors are stationary, then moves as far from its value at arming as EKF2's did. A record of
tens of seconds underestimates a long correlation time.
`scripts/px4-estimate-fit` prints these per flight and as a profile's values; it made
params/estimates/px4-sih.yaml. Offline stage: needs pyulog (`pip install '.[px4]'`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import numpy.typing as npt

from companion.evaluation.ulog_truth import ulog_topics
from sitl.engine.quat import qmul

Array = npt.NDArray[np.float64]
DT_S = 0.01  # s: the common grid the topics are resampled on (EKF2's output period)
WHITE_WINDOW_S = 0.2  # s: the running mean the white part is taken about
AIRBORNE_M = 0.3  # m above the truth at rest: airborne
GROUPS = ("position_xy", "position_z", "velocity_xy", "velocity_z", "attitude")


@dataclass(frozen=True)
class GroupFit:
    gm_sigma: float  # rms of the correlated part, the group's unit (m, m/s, rad); fit_ulog's
    # position groups: as a stationary process's sigma (see above)
    gm_tau_s: float  # 1/e lag of its autocorrelation, s (NaN: it never fell to 1/e)
    white: float  # sigma of the rest


def correlation_time(x: Array, dt: float) -> float:
    """The lag (s) at which the autocorrelation of x (N,) first falls below 1/e."""
    x = x - x.mean()
    n = len(x)
    f = np.fft.rfft(x, 2 * n)
    r = np.fft.irfft(f * np.conj(f))[:n]
    if r[0] <= 0:
        return float("nan")
    below = np.nonzero(r / r[0] < np.exp(-1.0))[0]
    return float(below[0] * dt) if len(below) else float("nan")


def fit_group(err: Array, dt: float = DT_S) -> GroupFit:
    """err (N, axes): one group's error on a uniform grid of dt s."""
    n = max(1, round(WHITE_WINDOW_S / dt))
    if len(err) <= 4 * n:
        raise ValueError(f"{len(err)} samples: too few to fit (at least {4 * n + 1})")
    kernel = np.ones(n) / n
    slow = np.stack([np.convolve(err[:, j], kernel, "same") for j in range(err.shape[1])],
                    axis=1)[n:-n]
    fast = err[n:-n] - slow
    taus = [correlation_time(slow[:, j], dt) for j in range(slow.shape[1])]
    return GroupFit(float(np.sqrt(np.mean(slow ** 2))), float(np.nanmean(taus)),
                    float(fast.std()))


def _quat_error(q_est: Array, q_true: Array) -> Array:
    """(N, 3) rad: the small rotation from the true attitude to the estimate (body frame)."""
    w, x, y, z = q_true.T
    e = np.stack(qmul(w, -x, -y, -z, *q_est.T), axis=1)  # the engine's product, on arrays
    return np.asarray(2.0 * e[:, 1:] * np.sign(e[:, :1]))


def fit_ulog(path: Path) -> dict[str, GroupFit]:
    """Each group's fit over the airborne part of one PX4 SIH ULog."""
    topics = ["vehicle_local_position", "vehicle_local_position_groundtruth", "vehicle_attitude",
              "vehicle_attitude_groundtruth", "vehicle_status"]
    d = ulog_topics(path, topics, " (PX4 SIH logs the ground truth; a real vehicle's log has none)")
    est, true = d["vehicle_local_position"], d["vehicle_local_position_groundtruth"]
    t0 = max(float(d[k]["timestamp"][0]) for k in topics[:4]) / 1e6
    t1 = min(float(d[k]["timestamp"][-1]) for k in topics[:4]) / 1e6
    t = np.arange(t0, t1, DT_S)

    def at(topic: dict[str, Array], keys: list[str]) -> Array:
        ts = np.asarray(topic["timestamp"], float) / 1e6
        return np.stack([np.interp(t, ts, np.asarray(topic[k], float)) for k in keys], axis=1)

    status = d["vehicle_status"]
    armed = at(status, ["arming_state"])[:, 0] == 2  # vehicle_status ARMING_STATE_ARMED
    z_true = at(true, ["z"])[:, 0]
    airborne = armed & (z_true < z_true[0] - AIRBORNE_M)
    if airborne.sum() * DT_S < 5.0:
        raise ValueError(f"{path}: airborne for {airborne.sum() * DT_S:.1f} s, too short to fit")
    pos = at(est, ["x", "y", "z"]) - at(true, ["x", "y", "z"])
    pos = pos - pos[int(np.argmax(armed))]  # from the error at arming: the origin's taken out
    vel = at(est, ["vx", "vy", "vz"]) - at(true, ["vx", "vy", "vz"])
    quat = [f"q[{i}]" for i in range(4)]
    q_est, q_true = at(d["vehicle_attitude"], quat), at(d["vehicle_attitude_groundtruth"], quat)
    att = _quat_error(q_est / np.linalg.norm(q_est, axis=1)[:, None],
                      q_true / np.linalg.norm(q_true, axis=1)[:, None])
    parts = {"position_xy": pos[:, :2], "position_z": pos[:, 2:], "velocity_xy": vel[:, :2],
             "velocity_z": vel[:, 2:], "attitude": att[:, :2]}  # tilt: yaw is not modelled apart
    fits = {g: fit_group(parts[g][airborne]) for g in GROUPS}
    for g in ("position_xy", "position_z"):  # measured from arming: the stationary sigma
        fits[g] = replace(fits[g], gm_sigma=fits[g].gm_sigma / math.sqrt(2.0))
    return fits
