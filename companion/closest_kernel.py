"""The closest-point search compiled with numba: one implementation for the control loop's single
queries (about 2 us instead of 30 us in numpy) and the evaluator's thousands.

For each query q: the table point (every CLOSEST_TABLE_STEP_S) nearest q within the window (or
the whole path), then two Newton steps on (p_d(t) - q) . v_d(t) = 0 inside the neighbouring
cells, evaluated on the quintic itself; the table point is kept where Newton does worse.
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
def closest_points(q: Array, hint: Array, window: float, ts: Array, ps: Array, knots: Array,
                   coeffs: Array, out_t: Array, out_p: Array) -> None:  # pragma: no cover
    """Fill out_t (M,) and out_p (M, 3) for queries q (M, 3); window <= 0 searches everything."""
    n = ts.shape[0]
    step = ts[1] - ts[0]
    for m in range(q.shape[0]):
        a, b = 0, n
        if window > 0.0:
            a = min(max(int(np.floor((hint[m] - window) / step)), 0), n - 1)
            b = max(min(int(np.ceil((hint[m] + window) / step)) + 1, n), a + 1)
        best, i = np.inf, a
        for k in range(a, b):
            d = 0.0
            for j in range(3):
                e = ps[k, j] - q[m, j]
                d += e * e
            if d < best:
                best, i = d, k
        t_lo, t_hi = ts[max(i - 1, 0)], ts[min(i + 1, n - 1)]
        t = ts[i]
        for _ in range(2):
            pva = _pva(t, knots, coeffs)
            g, h = 0.0, 0.0
            for j in range(3):
                e = pva[j] - q[m, j]
                g += e * pva[3 + j]
                h += pva[3 + j] * pva[3 + j] + e * pva[6 + j]
            if h > 1e-12:
                t = min(max(t - g / h, t_lo), t_hi)
        pva = _pva(t, knots, coeffs)
        d = 0.0
        for j in range(3):
            e = pva[j] - q[m, j]
            d += e * e
        if d <= best:
            out_t[m] = t
            for j in range(3):
                out_p[m, j] = pva[j]
        else:
            out_t[m] = ts[i]
            for j in range(3):
                out_p[m, j] = ps[i, j]


def closest(q: Array, hint: Array | None, window_s: float | None, ts: Array, ps: Array,
            knots: Array, coeffs: Array) -> tuple[Array, Array]:
    qf = np.ascontiguousarray(q, dtype=np.float64).reshape(-1, 3)
    m = qf.shape[0]
    h = np.zeros(m) if hint is None else np.ascontiguousarray(
        np.broadcast_to(np.asarray(hint, dtype=np.float64), (m,)))
    out_t, out_p = np.empty(m), np.empty((m, 3))
    closest_points(qf, h, -1.0 if hint is None or window_s is None else float(window_s),
                   ts, ps, knots, coeffs, out_t, out_p)
    return out_t, out_p
