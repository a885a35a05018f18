"""Minimum-jerk trajectories (Mellinger and Kumar): quintic segments through waypoints.

p_d(t), v_d(t), a_d(t) in local NED, metres and seconds, vectorized over times.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import numpy.typing as npt

from companion import closest_kernel

Array = npt.NDArray[np.float64]
# Spacing of the table the closest-point search scans before refining on the polynomial (s):
# 10 ms at 2 m/s is 2 cm, well inside the basin of the Newton refinement.
CLOSEST_TABLE_STEP_S = 0.01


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

    @cached_property
    def _pva_coeffs(self) -> Array:
        """(S, 6, 9): coefficients of p, v and a side by side in the power basis of p, so that
        one product evaluates all three."""
        i = np.arange(6, dtype=float)[None, :, None]
        dc = np.zeros_like(self.coeffs)
        dc[:, :5] = i[:, 1:] * self.coeffs[:, 1:]
        ddc = np.zeros_like(self.coeffs)
        ddc[:, :4] = i[:, 1:5] * dc[:, 1:5]
        return np.concatenate([self.coeffs, dc, ddc], axis=2)

    @cached_property
    def _knot_list(self) -> list[float]:
        return [float(k) for k in self.knots]

    def _pva1(self, t: float) -> Array:
        """p, v, a at one time as one (9,) array: the control loop's path, without broadcasting
        (a few microseconds instead of tens)."""
        tc = min(max(t, 0.0), self.duration)
        seg = min(bisect.bisect_right(self._knot_list, tc) - 1, len(self.coeffs) - 1)
        tau = tc - self._knot_list[seg]
        t2 = tau * tau
        out: Array = np.array([1.0, tau, t2, t2 * tau, t2 * t2, t2 * t2 * tau]) @ self._pva_coeffs[seg]
        if not 0.0 <= t <= self.duration:
            out[3:] = 0.0
        return out

    def sample(self, t: npt.ArrayLike) -> tuple[Array, Array, Array]:
        """Position (m), velocity (m/s), acceleration (m/s^2) at times t: each (..., 3)."""
        if isinstance(t, float | int):
            pva = self._pva1(float(t))
            return pva[:3], pva[3:6], pva[6:]
        t = np.asarray(t, dtype=float)
        # minimum/maximum, not np.clip: clip costs 5 us a call, and this runs in the control loop
        tc = np.minimum(np.maximum(t, 0.0), self.duration)
        seg = np.minimum(np.searchsorted(self.knots, tc, side="right") - 1, len(self.coeffs) - 1)
        powers = (tc - self.knots[seg])[..., None] ** np.arange(6)  # (..., 6)
        pva = (powers[..., None, :] @ self._pva_coeffs[seg])[..., 0, :]  # (..., 9)
        inside = ((t >= 0.0) & (t <= self.duration))[..., None]  # at rest before and after
        return pva[..., :3], pva[..., 3:6] * inside, pva[..., 6:] * inside

    def position(self, t: npt.ArrayLike) -> Array:
        return self.sample(t)[0]

    @cached_property
    def _table(self) -> tuple[Array, Array, Array]:
        """Times (s), positions (m) and arc lengths (m, chords between the 10 ms points)."""
        n = max(2, math.ceil(self.duration / CLOSEST_TABLE_STEP_S) + 1)
        ts = np.linspace(0.0, self.duration, n)
        ps = self.position(ts)
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(ps, axis=0), axis=1))])
        return ts, ps, arc

    @property
    def length(self) -> float:
        """The path's length (m): holds add none."""
        return float(self._table[2][-1])

    def arc_length(self, t: float) -> float:
        """Metres along the path at time t (s): the progress of p_d(t)."""
        ts, _, arc = self._table
        return float(np.interp(t, ts, arc))

    def closest(self, q: npt.ArrayLike, s_hint: npt.ArrayLike | None = None,
                window_m: float | None = None, s_clock: npt.ArrayLike | None = None,
                ) -> tuple[Array, Array, Array]:
        """The paper's closest point: argmin over t of |q - p_d(t)|, for points q (..., 3).

        Returns the times (...), the points (..., 3) and their arc lengths (..., m). Without a
        hint the search spans the whole trajectory (the paper's argmin). With s_hint (m along
        the path, one per point: where the vehicle was) and window_m only the path within
        window_m metres of arc of the hint is searched: on a path that crosses or loops back,
        that is the point of the current pass, not of another one that happens to lie nearer.
        With s_clock (m: the desired point's progress, arc_length(t)) the span reaches from
        the hint to it as well: a vehicle cutting a sharp corner finds its closest point on
        the next leg, more than a window ahead of where it was, and the clock is there. The
        table minimum is refined by Newton steps on (p_d(t) - q) . v_d(t) = 0, kept inside the
        neighbouring table cells, so the result is the exact local minimum. Within a hold
        every time gives the same point; the earliest is returned.
        """
        qa = np.asarray(q, dtype=float)
        shape = qa.shape[:-1]
        lo = hi = None
        if s_hint is not None and window_m is not None:
            a = np.asarray(s_hint, dtype=float)
            b = a if s_clock is None else np.asarray(s_clock, dtype=float)
            lo, hi = np.minimum(a, b) - window_m, np.maximum(a, b) + window_m
        t, p, s = closest_kernel.closest(qa, lo, hi, *self._table, self.knots, self._pva_coeffs)
        return t.reshape(shape), p.reshape((*shape, 3)), s.reshape(shape)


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
