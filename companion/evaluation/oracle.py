"""The perfect predictor: the simulator itself, cloned at the vehicle's current state.

Only the evaluator has one (it owns the simulation); it is the floor a learned predictor can
approach, under either correction law.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from companion.tracker.predictor import Now
from sitl.engine import Engine

Array = npt.NDArray[np.float64]


class OraclePredictor:
    """Rolls vehicle `row` of `engine` forward exactly, along M candidate setpoint sequences."""

    def __init__(self, engine: Engine, row: int, substeps: int) -> None:
        self.engine, self.row, self.substeps = engine, row, substeps
        self._scratch: dict[int, Engine] = {}

    def rollout(self, now: Now, sp: Array, sp_v: Array, ref_a: Array) -> Array:
        m, horizon = sp.shape[:2]
        clone = self._scratch.get(m)
        if clone is None:
            clone = Engine(self.engine.vehicle, self.engine.fc, n=m,
                           physics_rate_hz=self.engine.physics_rate_hz, threads=1)
            self._scratch[m] = clone
        clone.state = self.engine.state.take(np.full(m, self.row))
        out = np.empty((m, horizon, 3))
        for h in range(horizon):
            clone.set_setpoint(position=sp[:, h], velocity=sp_v[:, h])
            clone.advance(self.substeps)
            out[:, h] = clone.position
        return out
