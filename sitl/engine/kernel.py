"""The stepping loop over vehicles and physics steps: controller, then rigid body, each step."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from numba import njit

from sitl import layout as L
from sitl.engine.fc import controller
from sitl.engine.physics import fault_value, rigid_body_step
from sitl.fcparams import FCGains
from sitl.vehicle import VehicleConst

Array = npt.NDArray[np.float64]


# nogil: the engine runs row blocks of a large batch on several threads at once (numba's
# parfors cannot take the tuple constants, and threads over row blocks need nothing more).
@njit(cache=True, nogil=True)
def advance_rows(X: Array, M: Array, S: Array, F: Array, W: Array, V: VehicleConst,
                 G: FCGains, t0: float, dt: float, n_steps: int, i0: int, i1: int) -> None:
    """Advance vehicles i0..i1-1 by n_steps physics steps of dt seconds from time t0."""
    a_up = 1.0 - math.exp(-dt / V.tau_up)  # exact first-order motor response over one step
    a_down = 1.0 - math.exp(-dt / V.tau_down)
    for i in range(i0, i1):
        for k in range(n_steps):
            t = t0 + k * dt
            roll_bias = fault_value(F, i, L.CH_ROLL_BIAS, t)
            pitch_bias = fault_value(F, i, L.CH_PITCH_BIAS, t)
            u0, u1, u2, u3 = controller(i, X, M, S, V, G, roll_bias, pitch_bias, dt)
            rigid_body_step(i, X, M, F, W, V, u0, u1, u2, u3, t, dt, a_up, a_down)
