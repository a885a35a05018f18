"""Multi-step prediction: feed the model's own predictions back along a known setpoint sequence."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from companion.learning.features import StepInputs
from companion.learning.model import Model

Array = npt.NDArray[np.float64]


def rollout(model: Model, p: Array, v: Array, a: Array, prev_sp: Array, prev_sp_v: Array,
            sp: Array, sp_v: Array, ref_a: Array) -> tuple[Array, Array]:
    """Predicted positions and velocities after each of H setpoints, for M starts at once.

    p, v, a, prev_sp, prev_sp_v: (M, 3) the state at step k and the setpoint sent at k-1.
    sp, sp_v, ref_a: (M, H, 3) the setpoints to be sent at k..k+H-1 (and a_d(k+1..k+H)).
    Returns (M, H, 3) positions p(k+1..k+H) and velocities.
    """
    fs = model.features
    dt = model.dt
    horizon = sp.shape[1]
    out_p = np.empty_like(sp)
    out_v = np.empty_like(sp)
    for h in range(horizon):
        x = fs.x(StepInputs(p, v, a, sp[:, h], sp_v[:, h], prev_sp, prev_sp_v, ref_a[:, h]))
        p_next, v_next = fs.next_state(p, v, model.predict(x), dt)
        a = (v_next - v) / dt
        p, v = p_next, v_next
        prev_sp, prev_sp_v = sp[:, h], sp_v[:, h]
        out_p[:, h], out_v[:, h] = p, v
    return out_p, out_v
