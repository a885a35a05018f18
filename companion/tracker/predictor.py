"""What the Tracker asks of a predictor: where the vehicle goes under candidate setpoints.

A predictor rolls the vehicle forward from the present along M candidate setpoint sequences of
H steps at once. The learned predictor is an adapted model fed its own predictions back; the
evaluator's oracle (companion.evaluation.oracle) is the simulator itself, cloned.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import numpy.typing as npt

from companion.learning.features import StepInputs
from companion.learning.model import Model
from companion.learning.rollout import rollout

Array = npt.NDArray[np.float64]
# An adapted model may be finite yet huge off its data; the Tracker's guard catches the
# overflowing prediction and falls back, so the overflow need not warn in the control loop
# (an np.errstate block would cost more than the prediction's arithmetic).
warnings.filterwarnings("ignore", category=RuntimeWarning, module=r"companion\.learning\.network")


@dataclass(frozen=True)
class Now:
    """The present as the Tracker sees it at step k (each (3,), SI, NED)."""

    p: Array  # p(k), m
    v: Array  # v(k), m/s
    a: Array  # a(k) = (v(k) - v(k-1)) / dt, m/s^2, from telemetry alone
    prev_sp: Array  # r(k): the position setpoint sent at step k-1
    prev_sp_v: Array  # r_v(k)


class Predictor(Protocol):
    def rollout(self, now: Now, sp: Array, sp_v: Array, ref_a: Array) -> Array:
        """Positions p~(k+1..k+H), (M, H, 3), under setpoints sp, sp_v (M, H, 3) sent at
        k..k+H-1 (ref_a: the desired accelerations a_d(k+1..k+H), for models that use them)."""
        ...


@dataclass(frozen=True)
class ModelPredictor:
    """An adapted model, rolled out along the candidate setpoints."""

    model: Model

    def rollout(self, now: Now, sp: Array, sp_v: Array, ref_a: Array) -> Array:
        m, horizon = sp.shape[:2]
        if m == 1 and horizon == 1:  # the paper's one-step predictions: the control loop's path
            fs = self.model.features
            x = fs.x(StepInputs(now.p[None], now.v[None], now.a[None], sp[:, 0], sp_v[:, 0],
                                now.prev_sp[None], now.prev_sp_v[None], ref_a[:, 0]))
            p1, _ = fs.next_state(now.p[None], now.v[None], self.model.predict(x), self.model.dt)
            return p1[:, None, :]

        return self.rollouts([now] * m, sp, sp_v, ref_a)

    def rollouts(self, starts: Sequence[Now], sp: Array, sp_v: Array, ref_a: Array) -> Array:
        """Positions (M, H, 3) from M different starts, along their own sequences, in one
        rollout (the look-ahead and the replay that measures the model's bias share it)."""
        def rows(name: str) -> Array:
            return np.stack([getattr(s, name) for s in starts])

        p, _ = rollout(self.model, rows("p"), rows("v"), rows("a"), rows("prev_sp"),
                       rows("prev_sp_v"), sp, sp_v, ref_a)
        return p
