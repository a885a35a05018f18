"""Deviation from the path: the paper's path deviation and the time-indexed tracking error,
measured alike by a flight on its own log and by the evaluator."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from companion.trajectory import Trajectory

Array = npt.NDArray[np.float64]


def path_deviation(traj: Trajectory, p: Array) -> Array:
    """The paper's deviation: distance (m) from each p (N, 3) to the closest point of the whole
    desired path (the global argmin; the evaluator's paths do not cross themselves)."""
    _, nearest, _ = traj.closest(p)
    return np.asarray(np.linalg.norm(p - nearest, axis=-1))


def tracking_error(traj: Trajectory, t: Array, p: Array) -> Array:
    """|p(t) - p_d(t)| (m): sees lag along the path, which the path deviation does not."""
    return np.asarray(np.linalg.norm(p - traj.position(t), axis=-1))


def estimate_floor(traj: Trajectory, p: Array, err: Array) -> Array:
    """The deviation (m) a perfect tracker of the estimate would fly: the autopilot flies its
    estimate onto the path, so the truth sits the estimate's error (err = estimate - truth,
    (N, 3)) off it; the part of err across the path is a floor no companion can see below."""
    _, nearest, _ = traj.closest(p)
    return path_deviation(traj, nearest - err)
