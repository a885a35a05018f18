"""The estimator's output: what the flight controller and the telemetry see instead of the truth.

A vehicle's estimate is its true state plus an error: per axis group (position horizontal and
vertical, velocity horizontal and vertical, attitude) a first-order Gauss-Markov part (sigma,
correlation time) and a white part held over one estimator period (EKF2 publishes at 100 Hz),
plus a constant offset, the local origin (where the estimate had its first fix) and the
sensor-side faults (a position bias; an IMU mount rotation the estimator does not know about,
PX4's SENS_BOARD_X_OFF / Y_OFF). Rates come from the gyro and are taken as exact.

The noise is a counter-based stream per vehicle (a hash of the vehicle's seed and the update
count), so a vehicle's estimate does not depend on which other vehicles share its batch, on the
thread that stepped it, or on how the steps were split into advance() calls.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from numba import njit

from sitl import layout as L
from sitl.engine.jit import stepping
from sitl.engine.physics import fault_value
from sitl.engine.quat import euler_to_quat, qmul

Array = npt.NDArray[np.float64]

_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_S30, _S27, _S31, _S11 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11)
_TWO_M53 = 1.0 / 9007199254740992.0
# the group of each of the nine error components: position x, y, z, velocity x, y, z, attitude
_GROUP = (0, 0, 1, 2, 2, 3, 4, 4, 4)


@njit(cache=True, inline="always")
def _splitmix(z: np.uint64) -> np.uint64:
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@njit(cache=True, inline="always")
def _uniform(key: np.uint64, n: np.uint64) -> float:
    """A uniform number in (0, 1), the n-th of the stream `key`."""
    # (z >> 11) < 2^53 converts to float exactly through int64, one instruction; the unsigned
    # conversion takes a branchy sequence on x86-64
    return (float(np.int64(_splitmix(key + n * _GOLDEN) >> _S11)) + 0.5) * _TWO_M53


# Acklam's rational approximation of the inverse normal CDF (relative error below 1.2e-9): one
# uniform per normal, and in the central 95 % no transcendental function at all, where
# Box-Muller took a log, a square root, a sine and a cosine per pair (most of the estimator's
# cost in a large batch)
_A = (-3.969683028665376e+01, 2.209460984245205e+02, -2.759285104469687e+02,
      1.383577518672690e+02, -3.066479806614716e+01, 2.506628277459239e+00)
_B = (-5.447609879822406e+01, 1.615858368580409e+02, -1.556989798598866e+02,
      6.680131188771972e+01, -1.328068155288572e+01)
_C = (-7.784894002430293e-03, -3.223964580411365e-01, -2.400758277161838e+00,
      -2.549732539343734e+00, 4.374664141464968e+00, 2.938163982698783e+00)
_D = (7.784695709041462e-03, 3.224671290700398e-01, 2.445134137142996e+00,
      3.754408661907416e+00)
_P_LOW = 0.02425
_DRAWS = np.uint64(18)  # per update: nine correlated drives, then nine white parts


@njit(cache=True, inline="always")
def _tail(p: float) -> float:
    """The inverse normal CDF below _P_LOW (negative)."""
    q = math.sqrt(-2.0 * math.log(p))
    num = ((((_C[0] * q + _C[1]) * q + _C[2]) * q + _C[3]) * q + _C[4]) * q + _C[5]
    return num / ((((_D[0] * q + _D[1]) * q + _D[2]) * q + _D[3]) * q + 1.0)


@njit(cache=True, inline="always")
def inverse_normal(p: float) -> float:
    """The standard normal quantile of p in (0, 1)."""
    if p < _P_LOW:
        return _tail(p)
    if p > 1.0 - _P_LOW:
        return -_tail(1.0 - p)
    q = p - 0.5
    r = q * q
    num = (((((_A[0] * r + _A[1]) * r + _A[2]) * r + _A[3]) * r + _A[4]) * r + _A[5]) * q
    return num / (((((_B[0] * r + _B[1]) * r + _B[2]) * r + _B[3]) * r + _B[4]) * r + 1.0)


@njit(cache=True, inline="always")
def _normal(key: np.uint64, n: np.uint64) -> float:
    """The standard normal of counter n of stream `key`."""
    return inverse_normal(_uniform(key, n))


@njit(cache=True, inline="always")
def normal(seed: float, count: float, j: int) -> float:
    """A standard normal: draw j (0 to 17) of update `count` of stream `seed`; every draw of
    every update has its own counter, so no two are the same number."""
    return _normal(np.uint64(np.int64(seed)), np.uint64(np.int64(count)) * _DRAWS + np.uint64(j))


@njit(cache=True, inline="always")
def update_errors(i: int, E: Array, P: Array) -> None:
    """One estimator period: the Gauss-Markov parts decay and are driven, the white part redrawn."""
    count = E[i, L.E_COUNT] + 1.0
    E[i, L.E_COUNT] = count
    key = np.uint64(np.int64(P[i, L.EP_SEED]))
    base = np.uint64(np.int64(count)) * _DRAWS
    for j in range(9):
        g = _GROUP[j]
        phi = P[i, L.EP_PHI + g]  # the group's decay and drive, made with the profile's row
        if phi >= 0.0:
            E[i, L.E_GM + j] = (phi * E[i, L.E_GM + j]
                                + P[i, L.EP_DRIVE + g] * _normal(key, base + np.uint64(j)))
        else:
            E[i, L.E_GM + j] = 0.0
        white = P[i, L.EP_WHITE + g]  # a group without a white part draws nothing (counters:
        E[i, L.E_WHITE + j] = (white * _normal(key, base + np.uint64(9 + j))  # no shift)
                               if white != 0.0 else 0.0)


@stepping
def sense(i: int, X: Array, XE: Array, E: Array, P: Array, F: Array, t: float) -> None:
    """Vehicle i's estimate at time t (s) into XE[i]: the state its controller flies on."""
    if P[i, L.EP_ON] > 0.5:
        while t >= E[i, L.E_NEXT]:
            update_errors(i, E, P)
            E[i, L.E_NEXT] += P[i, L.EP_PERIOD]
    for k in range(3):
        XE[i, L.PX + k] = (X[i, L.PX + k] + P[i, L.EP_ORIGIN + k] + P[i, L.EP_OFFSET + k]
                           + fault_value(F, i, L.CH_EST_BIAS + k, t)
                           + E[i, L.E_GM + k] + E[i, L.E_WHITE + k])
        XE[i, L.VX + k] = X[i, L.VX + k] + E[i, L.E_GM + 3 + k] + E[i, L.E_WHITE + 3 + k]
        XE[i, L.WX + k] = X[i, L.WX + k]
    roll = (E[i, L.E_GM + 6] + E[i, L.E_WHITE + 6]
            + fault_value(F, i, L.CH_BOARD_ROLL, t))
    pitch = (E[i, L.E_GM + 7] + E[i, L.E_WHITE + 7]
             + fault_value(F, i, L.CH_BOARD_PITCH, t))
    yaw = E[i, L.E_GM + 8] + E[i, L.E_WHITE + 8]
    if (roll == E[i, L.E_ATT_IN] and pitch == E[i, L.E_ATT_IN + 1]
            and yaw == E[i, L.E_ATT_IN + 2]):  # the same angles: the same quaternion, no trig
        ew, ex, ey, ez = E[i, L.E_ATT_Q], E[i, L.E_ATT_Q + 1], E[i, L.E_ATT_Q + 2], E[i, L.E_ATT_Q + 3]
    else:
        ew, ex, ey, ez = euler_to_quat(roll, pitch, yaw)  # the error, in the body frame
        E[i, L.E_ATT_IN], E[i, L.E_ATT_IN + 1], E[i, L.E_ATT_IN + 2] = roll, pitch, yaw
        E[i, L.E_ATT_Q], E[i, L.E_ATT_Q + 1], E[i, L.E_ATT_Q + 2], E[i, L.E_ATT_Q + 3] = (
            ew, ex, ey, ez)
    qw, qx, qy, qz = qmul(X[i, L.QW], X[i, L.QX], X[i, L.QY], X[i, L.QZ], ew, ex, ey, ez)
    XE[i, L.QW], XE[i, L.QX], XE[i, L.QY], XE[i, L.QZ] = qw, qx, qy, qz


@njit(cache=True, inline="always")
def publish(i: int, XE: Array, R: Array, slot: int, t: float) -> None:
    """Record the estimate of time t in the ring slot (the delayed output reads it later)."""
    R[i, slot, L.R_T] = t
    for k in range(3):
        R[i, slot, L.R_P + k] = XE[i, L.PX + k]
        R[i, slot, L.R_V + k] = XE[i, L.VX + k]
    for k in range(4):
        R[i, slot, L.R_Q + k] = XE[i, L.QW + k]
