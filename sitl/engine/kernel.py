"""The stepping loop over vehicles and physics steps: estimate, controller, rigid body, each step."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from sitl import layout as L
from sitl.engine.estimator import publish, sense
from sitl.engine.fc import controller
from sitl.engine.jit import stepping, stepping_nogil
from sitl.engine.physics import fault_value, rigid_body_step
from sitl.fcparams import FCGains
from sitl.vehicle import VehicleConst

Array = npt.NDArray[np.float64]


# nogil: the engine runs row blocks of a large batch on several threads at once (numba's
# parfors cannot take the tuple constants, and threads over row blocks need nothing more).
@stepping_nogil
def advance_rows(X: Array, XE: Array, M: Array, S: Array, F: Array, W: Array, E: Array,
                 P: Array, R: Array, V: VehicleConst, G: FCGains, t0: float, k0: int, dt: float,
                 n_steps: int, i0: int, i1: int, estimating: bool, delaying: bool) -> None:
    """Advance vehicles i0..i1-1 by n_steps physics steps of dt seconds from time t0 (step k0).

    Estimating, the controller flies on the estimate XE (else on the truth X itself, so that a
    batch without estimate errors is computed exactly as before they existed); delaying, every
    step's estimate goes into the ring R for the delayed read-out.
    """
    a_up = 1.0 - math.exp(-dt / V.tau_up)  # exact first-order motor response over one step
    a_down = 1.0 - math.exp(-dt / V.tau_down)
    n_ring = R.shape[1]
    for i in range(i0, i1):
        sensed = XE if estimating else X
        for k in range(n_steps):
            t = t0 + k * dt
            if estimating:
                sense(i, X, XE, E, P, F, t)
                if delaying:
                    publish(i, XE, R, (k0 + k) % n_ring, t)
            roll_bias = fault_value(F, i, L.CH_ROLL_BIAS, t)
            pitch_bias = fault_value(F, i, L.CH_PITCH_BIAS, t)
            u0, u1, u2, u3 = controller(i, sensed, M, S, V, G, roll_bias, pitch_bias, dt)
            rigid_body_step(i, X, M, F, W, V, u0, u1, u2, u3, t, dt, a_up, a_down)
        if estimating:  # the estimate of the time the step ends at, for the read-outs
            t = t0 + n_steps * dt
            sense(i, X, XE, E, P, F, t)
            if delaying:
                publish(i, XE, R, (k0 + n_steps) % n_ring, t)


@stepping
def prime(X: Array, XE: Array, E: Array, P: Array, F: Array, R: Array, t: float,
          fresh: npt.NDArray[np.bool_], refill: bool) -> None:
    """The estimate of time t for the `fresh` vehicles (a reset: their noise stream takes one
    step), and every ring slot filled with it; with `refill`, every other vehicle's ring too
    (a resized ring), with the estimate it has, its noise stream untouched."""
    for i in range(X.shape[0]):
        if fresh[i]:
            sense(i, X, XE, E, P, F, t)
        if fresh[i] or refill:
            for s in range(R.shape[1]):
                publish(i, XE, R, s, t)
