"""The correction laws: the paper's PID rule and the look-ahead integrator of `best`.

Deviations point from the vehicle to the path (closest point minus position), so a positive
gain moves the reference to the side opposite the drift (paper eqs. deviation, reference).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from companion.config import Gains

Array = npt.NDArray[np.float64]


def pid(e: Array, e_prev: Array, integral: Array, g: Gains) -> Array:
    """c = kp e + kd (e - e_prev) + ki integral.

    The paper's rule is pid(d~(k+1), d(k), sum_{t<=k} d(t) + d~(k+1)); the non-learned rule is
    the same on the observed deviation: pid(d(k), d(k-1), sum_{t<=k} d(t)).
    """
    return g.kp * e + g.kd * (e - e_prev) + g.ki * integral


def clamp_norm(v: Array, limit: float) -> Array:
    """v scaled down to norm `limit` if longer (direction kept)."""
    n = math.sqrt(float(v @ v))  # not np.linalg.norm: 4 times slower on a 3-vector
    return v * (limit / n) if n > limit else v


def across(x: Array, direction: Array) -> Array:
    """x (..., 3) without its part along `direction` (..., 3, any length; the path's velocity):
    what lies across the path. Where the direction is below 1 mm/s (a hold) x is kept whole."""
    speed = np.linalg.norm(direction, axis=-1, keepdims=True)
    along = np.divide(direction, speed, out=np.zeros_like(direction), where=speed > 1e-3)
    return np.asarray(x - (x * along).sum(axis=-1, keepdims=True) * along)


def lookahead_step(c_prev: Array, p_d: Array, expected: Array, d: Array, mask: Array,
                   step_gain: float, ki: float, bias: Array | None = None,
                   first: int | None = None, path_v: Array | None = None) -> Array:
    """c(k+1) = c(k) + gain e~ + ki d(k): an integrator on the predicted future error.

    e~ is the time-indexed error p_d - p~ predicted through the adapted model with the
    correction held at c(k), averaged over the second half of the horizon (p_d, expected:
    (H, 3) at k+1..k+H), where the vehicle has answered the setpoint; the observed deviation
    d(k) integrates what the model does not see. It needs the model's forecast, not its
    inverse: inverting a short-horizon rollout (a Gauss-Newton look-ahead) amplified the
    model's errors into oscillation here (docs/tracker.md). `bias`: how far the vehicle has
    been landing from the model's forecasts over the same part of the horizon (m), added to
    them. `first`: the forecast step the average starts at instead (0: the whole horizon).
    `path_v` (H, 3): the path's velocity at each p_d when the error is the path's (p_d the
    closest points): that error lies across the path, and so must the bias taken from it; its
    part along the path (a lagging cascade's forecasts trail by decimetres) would otherwise push
    the correction along the path, step after step.
    """
    half = len(p_d) // 2 if first is None else first
    e = (p_d[half:] - expected[half:]).mean(axis=0)
    if bias is not None:
        if path_v is not None:
            bias = across(bias, path_v[half:]).mean(axis=0)
        e = e - bias
    return np.asarray(c_prev + (step_gain * e + ki * d) * mask)
