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

    def arc_lengths(self, t: npt.ArrayLike) -> Array:
        """arc_length at each of the times t (s), m."""
        ts, _, arc = self._table
        return np.interp(np.asarray(t, dtype=np.float64), ts, arc)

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


def peak_speed(coeffs: Array, duration: float) -> float:
    """The largest |v| (m/s) of one quintic segment (6, 3) over [0, duration]: exact, at the
    roots of d|v|^2/dt, not a sampled maximum that could miss the peak between samples."""
    dc = (np.arange(1, 6, dtype=float)[:, None] * coeffs[1:])  # (5, 3): v(τ) = Σ dc_i τ^i
    speed2 = np.zeros(9)
    for axis in range(3):
        speed2 += np.convolve(dc[:, axis], dc[:, axis])
    slope = np.arange(1, 9, dtype=float) * speed2[1:]  # d|v|^2/dτ, increasing powers
    taus = [0.0, duration]
    if np.abs(slope).max() > 0.0:
        roots = np.roots(np.trim_zeros(slope[::-1], "f"))
        taus += [float(r.real) for r in roots if abs(r.imag) < 1e-9 and 0.0 < r.real < duration]
    powers = np.asarray(taus)[:, None] ** np.arange(9)
    return float(np.sqrt(max(0.0, float((powers @ speed2).max()))))


# The min-jerk rest-to-rest profile peaks at 15/8 of its average speed: the longest a segment
# timed for a cruise speed can need when it starts and ends at rest.
REST_TO_REST_PEAK = 15.0 / 8.0


def _cruise_duration(p0: Array, v0: Array, p1: Array, v1: Array, cruise: float) -> float | None:
    """The shortest duration (s) whose quintic from (p0, v0) to (p1, v1) never exceeds `cruise`
    (m/s), or None if none up to 4x the rest-to-rest one does (the ends' velocities point away).

    Shorter is faster everywhere, but with moving ends a long segment can overshoot and come
    back, so the peak is not monotonic in the duration: scan up from the average-speed bound,
    then bisect between the last too-fast duration and the first good one."""
    zero = np.zeros(3)
    length = float(np.linalg.norm(p1 - p0))
    lo = length / cruise  # the average speed can never exceed the peak
    def ok(T: float) -> bool:
        return peak_speed(quintic(p0, v0, zero, p1, v1, zero, T), T) <= cruise
    if ok(lo):
        return lo
    for k in range(1, 161):
        hi = lo * (1.0 + k * (4.0 * REST_TO_REST_PEAK - 1.0) / 160.0)
        if ok(hi):
            bad = lo * (1.0 + (k - 1) * (4.0 * REST_TO_REST_PEAK - 1.0) / 160.0)
            for _ in range(40):  # to a relative 1e-12 of the scan step: exact for our purposes
                mid = 0.5 * (bad + hi)
                bad, hi = (bad, mid) if ok(mid) else (mid, hi)
            return hi
    return None


def _corner_factor(three: Array) -> float:
    """The share of the cruise speed a waypoint is passed at, by the turn it makes: 1 straight
    on, 1/2 at a right angle, 0 turning back, (1 + cos turn) / 2; PX4 too slows into corners
    (its corner speed also depends on MPC_ACC_HOR and the acceptance radius, not modelled)."""
    a, b = three[1] - three[0], three[2] - three[1]
    cos_turn = float(np.dot(a, b) / (np.linalg.norm(a) * np.linalg.norm(b)))
    return 0.5 * (1.0 + cos_turn)


def _as_list(x: Sequence[float | None] | float | None, n: int) -> list[float | None]:
    if x is None or isinstance(x, float | int):
        return [None if x is None else float(x)] * n
    out = [None if v is None else float(v) for v in x]
    if len(out) != n:
        raise ValueError(f"need {n} segment timings, got {len(out)}")
    return out


def through(waypoints: npt.ArrayLike, *, speeds: Sequence[float | None] | float | None = None,
            durations: Sequence[float | None] | None = None,
            cruise: Sequence[float | None] | float | None = None,
            start_velocity: npt.ArrayLike | None = None,
            end_velocity: npt.ArrayLike | None = None) -> Trajectory:
    """Minimum-jerk segments through waypoints (N, 3), each timed by exactly one of an average
    speed (`speeds`, m/s), a duration (`durations`, s) or a cruise speed (`cruise`, m/s: PX4's
    meaning, the speed the segment never exceeds; it peaks at exactly that speed).

    Interior waypoints are passed along the direction from the previous to the next waypoint
    (Catmull-Rom), with zero acceleration, so velocity and acceleration are continuous; at the
    mean of the neighbouring average speeds, or, next to a cruise segment, at the lower of the
    two (a cruise speed is a bound, not an average). The ends are at rest unless given. Where
    a cruise segment cannot meet its bound with the speed it is entered and left at (a sharp
    turn), the pass speeds at its ends are halved until it can: a waypoint at rest always can.
    """
    pts = np.asarray(waypoints, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 2:
        raise ValueError(f"need at least two 3-D waypoints, got shape {pts.shape}")
    if not np.isfinite(pts).all():
        raise ValueError("waypoints must be finite")
    n = len(pts) - 1
    lengths = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    if speeds is None and durations is None and cruise is None:
        raise ValueError("give speeds, durations or cruise speeds for the segments")
    avg, dur, cru = _as_list(speeds, n), _as_list(durations, n), _as_list(cruise, n)
    T = np.full(n, np.nan)
    seg_speed = np.zeros(n)  # the speed an interior waypoint is passed at, from each side
    for i in range(n):
        given = [v for v in (avg[i], dur[i], cru[i]) if v is not None]
        if len(given) != 1:
            raise ValueError(f"segment {i}: give exactly one of a speed, a duration or a cruise "
                             "speed")
        if given[0] <= 0 or not math.isfinite(given[0]):
            raise ValueError(f"segment {i}: timing must be positive and finite, got {given[0]}")
        if lengths[i] <= 1e-9:
            raise ValueError(f"segment {i} has no length (repeated waypoint?)")
        d_i, a_i, c_i = dur[i], avg[i], cru[i]
        if d_i is not None:
            T[i] = d_i
        elif a_i is not None:
            T[i] = lengths[i] / a_i
        seg_speed[i] = c_i if c_i is not None else lengths[i] / T[i]
    vel = np.zeros((n + 1, 3))
    for i in range(1, n):
        d = pts[i + 1] - pts[i - 1]
        norm = float(np.linalg.norm(d))
        if norm > 1e-9:
            either_cruise = cru[i - 1] is not None or cru[i] is not None
            s = (min(seg_speed[i - 1], seg_speed[i]) * _corner_factor(pts[i - 1:i + 2])
                 if either_cruise else 0.5 * (seg_speed[i - 1] + seg_speed[i]))
            vel[i] = d / norm * s
    if start_velocity is not None:
        vel[0] = np.asarray(start_velocity, dtype=float)
    if end_velocity is not None:
        vel[-1] = np.asarray(end_velocity, dtype=float)
    _time_cruise_segments(pts, vel, T, cru)
    zero = np.zeros(3)
    coeffs = np.stack([quintic(pts[i], vel[i], zero, pts[i + 1], vel[i + 1], zero, float(T[i]))
                       for i in range(n)])
    return Trajectory(np.concatenate([[0.0], np.cumsum(T)]), coeffs)


def _time_cruise_segments(pts: Array, vel: Array, T: Array, cru: list[float | None]) -> None:
    """Durations of the cruise segments (in T, in place), slowing interior passes (in vel) where
    a segment cannot keep to its cruise speed otherwise."""
    n = len(T)
    for _ in range(60):  # each failure halves a pass speed: 60 halvings reach rest
        failed = False
        for i in range(n):
            c = cru[i]
            if c is None:
                continue
            d = _cruise_duration(pts[i], vel[i], pts[i + 1], vel[i + 1], c)
            if d is None:
                if i > 0:
                    vel[i] *= 0.5
                if i + 1 < n:
                    vel[i + 1] *= 0.5
                if not (i > 0 or i + 1 < n):
                    raise ValueError(f"segment {i}: its end velocities exceed the cruise speed")
                failed = True
                break
            T[i] = d
        if not failed:
            return
    raise ValueError("could not time the cruise segments (end velocities too fast)")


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
