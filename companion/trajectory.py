"""Minimum-jerk trajectories (Mellinger and Kumar): quintic segments through waypoints.

p_d(t), v_d(t), a_d(t) in local NED, metres and seconds, vectorized over times.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

Array = npt.NDArray[np.float64]


def quintic(p0: Array, v0: Array, a0: Array, p1: Array, v1: Array, a1: Array,
            duration: float) -> Array:
    """(6, 3) coefficients c so that p(τ) = Σ c_i τ^i meets both boundary states (min-jerk)."""
    T = duration
    dp = p1 - p0
    c3 = (20 * dp - (8 * v1 + 12 * v0) * T - (3 * a0 - a1) * T**2) / (2 * T**3)
    c4 = (-30 * dp + (14 * v1 + 16 * v0) * T + (3 * a0 - 2 * a1) * T**2) / (2 * T**4)
    c5 = (12 * dp - 6 * (v1 + v0) * T - (a0 - a1) * T**2) / (2 * T**5)
    return np.stack([p0, v0, a0 / 2.0, c3, c4, c5])


@dataclass(frozen=True)
class Trajectory:
    """Piecewise quintic trajectory; before 0 it waits at the start, after the end at the goal."""

    knots: Array  # (S+1,) s, segment start times, knots[0] = 0
    coeffs: Array  # (S, 6, 3)

    @property
    def duration(self) -> float:
        return float(self.knots[-1])

    def sample(self, t: npt.ArrayLike) -> tuple[Array, Array, Array]:
        """Position (m), velocity (m/s), acceleration (m/s^2) at times t: each (..., 3)."""
        t = np.asarray(t, dtype=float)
        tc = np.clip(t, 0.0, self.duration)
        seg = np.clip(np.searchsorted(self.knots, tc, side="right") - 1, 0, len(self.coeffs) - 1)
        tau = (tc - self.knots[seg])[..., None]
        c = self.coeffs[seg]  # (..., 6, 3)
        p = c[..., 0, :] + tau * (c[..., 1, :] + tau * (c[..., 2, :] + tau * (
            c[..., 3, :] + tau * (c[..., 4, :] + tau * c[..., 5, :]))))
        v = c[..., 1, :] + tau * (2 * c[..., 2, :] + tau * (3 * c[..., 3, :] + tau * (
            4 * c[..., 4, :] + tau * 5 * c[..., 5, :])))
        a = 2 * c[..., 2, :] + tau * (6 * c[..., 3, :] + tau * (12 * c[..., 4, :]
                                                              + tau * 20 * c[..., 5, :]))
        outside = ((t < 0.0) | (t > self.duration))[..., None]
        return p, np.where(outside, 0.0, v), np.where(outside, 0.0, a)

    def position(self, t: npt.ArrayLike) -> Array:
        return self.sample(t)[0]


def through(waypoints: npt.ArrayLike, *, speeds: Sequence[float] | float | None = None,
            durations: Sequence[float] | None = None, start_velocity: npt.ArrayLike | None = None,
            end_velocity: npt.ArrayLike | None = None) -> Trajectory:
    """Minimum-jerk segments through waypoints (N, 3), each with an average speed or a duration.

    Interior waypoints are passed at the mean of the neighbouring segment speeds along the
    direction from the previous to the next waypoint (Catmull-Rom), with zero acceleration, so
    velocity and acceleration are continuous. The ends are at rest unless given.
    """
    pts = np.asarray(waypoints, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 2:
        raise ValueError(f"need at least two 3-D waypoints, got shape {pts.shape}")
    if not np.isfinite(pts).all():
        raise ValueError("waypoints must be finite")
    n = len(pts) - 1
    lengths = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    if (speeds is None) == (durations is None):
        raise ValueError("give either speeds or durations for the segments")
    if durations is not None:
        T = np.broadcast_to(np.asarray(durations, dtype=float), (n,)).copy()
        seg_speed = lengths / T
    else:
        sp = np.broadcast_to(np.asarray(speeds, dtype=float), (n,)).copy()
        if (sp <= 0).any():
            raise ValueError(f"segment speeds must be positive, got {sp}")
        T = lengths / sp
        seg_speed = sp
    if (T <= 0).any() or not np.isfinite(T).all():
        raise ValueError(f"every segment needs a positive duration (repeated waypoint?), got {T}")
    vel = np.zeros((n + 1, 3))
    for i in range(1, n):
        d = pts[i + 1] - pts[i - 1]
        norm = float(np.linalg.norm(d))
        if norm > 1e-9:
            vel[i] = d / norm * 0.5 * (seg_speed[i - 1] + seg_speed[i])
    if start_velocity is not None:
        vel[0] = np.asarray(start_velocity, dtype=float)
    if end_velocity is not None:
        vel[-1] = np.asarray(end_velocity, dtype=float)
    zero = np.zeros(3)
    coeffs = np.stack([quintic(pts[i], vel[i], zero, pts[i + 1], vel[i + 1], zero, float(T[i]))
                       for i in range(n)])
    return Trajectory(np.concatenate([[0.0], np.cumsum(T)]), coeffs)


def hold(point: npt.ArrayLike, duration: float) -> Trajectory:
    """Stay at `point` for `duration` seconds."""
    p = np.asarray(point, dtype=float)
    c = np.zeros((1, 6, 3))
    c[0, 0] = p
    return Trajectory(np.array([0.0, float(duration)]), c)


def concatenate(pieces: Sequence[Trajectory]) -> Trajectory:
    """One trajectory flying the pieces one after another (each starts where the last ends)."""
    if not pieces:
        raise ValueError("nothing to concatenate")
    knots = [np.array([0.0])]
    t0 = 0.0
    for piece in pieces:
        knots.append(piece.knots[1:] + t0)
        t0 += piece.duration
    return Trajectory(np.concatenate(knots), np.concatenate([p.coeffs for p in pieces]))
