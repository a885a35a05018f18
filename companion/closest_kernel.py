"""The closest-point search compiled with numba: one implementation for the control loop's single
queries (about 2 us instead of 30 us in numpy) and the evaluator's thousands.

For each query q: the table point (every CLOSEST_TABLE_STEP_S) nearest q among those whose arc
length lies within the window about the hint (or the whole path), then two Newton steps on
(p_d(t) - q) . v_d(t) = 0 inside the neighbouring cells, evaluated on the quintic itself; the
table point is kept where Newton does worse. The window is in arc length (m), not time: a hold
is a piece of path with a duration and no length, and a rest-to-rest segment starts and ends
slowly, so a window in seconds could not see past a hold longer than itself, and saw only
centimetres of the segment after one (issue 14).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numba import njit

Array = npt.NDArray[np.float64]


@njit(cache=True, nogil=True)
def _pva(t: float, knots: Array, coeffs: Array) -> Array:  # pragma: no cover - compiled
    """p, v, a (9,) at t in [0, duration]: coeffs (S, 6, 9) in the power basis of each segment."""
    n_seg = coeffs.shape[0]
    lo, hi = 0, n_seg - 1
    while lo < hi:  # the last knot not after t
        mid = (lo + hi + 1) // 2
        if knots[mid] <= t:
            lo = mid
        else:
            hi = mid - 1
    tau = t - knots[lo]
    out = np.zeros(9)
    power = 1.0
    for i in range(6):
        for j in range(9):
            out[j] += power * coeffs[lo, i, j]
        power *= tau
    return out


@njit(cache=True, nogil=True)
def _arc_at(t: float, ts: Array, arc: Array) -> float:  # pragma: no cover - compiled
    """Arc length (m) at t, linear between table points (the table is 10 ms apart)."""
    n = ts.shape[0]
    step = ts[1] - ts[0]
    k = min(max(int(np.floor(t / step)), 0), n - 2)
    frac = min(max((t - ts[k]) / step, 0.0), 1.0)
    return float(arc[k] + frac * (arc[k + 1] - arc[k]))


@njit(cache=True, nogil=True)
def _one(q: Array, lo: float, hi: float, ts: Array, ps: Array, arc: Array, knots: Array,
         coeffs: Array, out_p: Array) -> tuple[float, float]:  # pragma: no cover - compiled
    """The closest point to q (3,) with arc length in [lo, hi] (m) into out_p; returns its time
    (s) and arc length (m)."""
    n = ts.shape[0]
    a = min(int(np.searchsorted(arc, lo, side="left")), n - 1)
    b = max(int(np.searchsorted(arc, hi, side="right")), a + 1)
    best, i = np.inf, a
    for k in range(a, b):
        d = 0.0
        for j in range(3):
            e = ps[k, j] - q[j]
            d += e * e
        if d < best:
            best, i = d, k
    t_lo, t_hi = ts[max(i - 1, 0)], ts[min(i + 1, n - 1)]
    t = ts[i]
    for _ in range(2):
        pva = _pva(t, knots, coeffs)
        g, h = 0.0, 0.0
        for j in range(3):
            e = pva[j] - q[j]
            g += e * pva[3 + j]
            h += pva[3 + j] * pva[3 + j] + e * pva[6 + j]
        if h > 1e-12:
            t = min(max(t - g / h, t_lo), t_hi)
    pva = _pva(t, knots, coeffs)
    d = 0.0
    for j in range(3):
        e = pva[j] - q[j]
        d += e * e
    if d <= best:
        for j in range(3):
            out_p[j] = pva[j]
        return t, _arc_at(t, ts, arc)
    for j in range(3):
        out_p[j] = ps[i, j]
    return float(ts[i]), float(arc[i])


@njit(cache=True, nogil=True)
def closest_points(q: Array, lo: Array, hi: Array, ts: Array, ps: Array, arc: Array,
                   knots: Array, coeffs: Array, out_t: Array, out_p: Array,
                   out_s: Array) -> None:  # pragma: no cover - compiled
    """Fill out_t (M,), out_p (M, 3), out_s (M,) for queries q (M, 3), each searched over the
    arc lengths [lo, hi] (m)."""
    for m in range(q.shape[0]):
        out_t[m], out_s[m] = _one(q[m], lo[m], hi[m], ts, ps, arc, knots, coeffs, out_p[m])


def closest(q: Array, lo: Array | None, hi: Array | None, ts: Array, ps: Array, arc: Array,
            knots: Array, coeffs: Array) -> tuple[Array, Array, Array]:
    """Times (M,), points (M, 3) and arc lengths (M,) of the closest points to q (..., 3) over
    the arc lengths [lo, hi] (m, one each or one for all; None: the whole path)."""
    qf = np.ascontiguousarray(q, dtype=np.float64).reshape(-1, 3)
    m = qf.shape[0]

    def each(x: Array | None, default: float) -> Array:
        v = np.full(m, default) if x is None else np.broadcast_to(np.asarray(x, dtype=float), (m,))
        return np.ascontiguousarray(v, dtype=np.float64)

    out_t, out_p, out_s = np.empty(m), np.empty((m, 3)), np.empty(m)
    closest_points(qf, each(lo, -np.inf), each(hi, np.inf), ts, ps, arc, knots, coeffs,
                   out_t, out_p, out_s)
    return out_t, out_p, out_s
