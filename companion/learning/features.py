"""Feature sets: what the network sees of a step and what it predicts.

Step k is one setpoint period Δ. At step k the companion knows the state p(k), v(k), the
setpoint r(k+1), r_v(k+1) it is about to send (the paper's p_d(k+1), v_d(k+1) before a
correction), the previous one r(k), r_v(k), and the reference's acceleration a_d(k+1). The
measured acceleration is a(k) = (v(k) - v(k-1)) / Δ, from telemetry alone.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import numpy.typing as npt

Array = npt.NDArray[np.float64]

# Input terms, each 3-D, computed from one step's quantities.
INPUT_TERMS = ("dr", "drv", "v", "a", "dr_prev", "drv_prev", "ref_a")
# Output terms (see FeatureSet.y): dp = p(k+1) - p(k); dp_res = dp - v(k) Δ; dv = v(k+1) - v(k).


@dataclass(frozen=True)
class StepInputs:
    """One step's quantities for N samples (each (N, 3))."""

    p: Array
    v: Array
    a: Array
    sp: Array  # r(k+1): the position setpoint sent at step k
    sp_v: Array  # r_v(k+1)
    prev_sp: Array  # r(k): the setpoint sent at step k-1
    prev_sp_v: Array
    ref_a: Array  # a_d(k+1)


@dataclass(frozen=True)
class FeatureSet:
    name: str
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    description: str

    @property
    def n_in(self) -> int:
        return 3 * len(self.inputs)

    @property
    def n_out(self) -> int:
        return 3 * len(self.outputs)

    @cached_property
    def _columns(self) -> npt.NDArray[np.intp]:
        """Columns of the stacked terms (see x) that this set's inputs take, in order."""
        return np.concatenate([np.arange(3 * INPUT_TERMS.index(t), 3 * INPUT_TERMS.index(t) + 3)
                               for t in self.inputs])

    def x(self, s: StepInputs) -> Array:
        """(N, n_in) network inputs (also for one sample: this runs in the control loop, so the
        terms are stacked once and the set's columns taken, instead of one array per term)."""
        stacked = np.concatenate([s.sp - s.p, s.sp_v - s.v, s.v, s.a, s.prev_sp - s.p,
                                  s.prev_sp_v - s.v, s.ref_a], axis=-1)  # INPUT_TERMS order
        return stacked[..., self._columns]

    def y(self, p: Array, v: Array, p_next: Array, v_next: Array, dt: float) -> Array:
        """(N, n_out) targets from the state at k and k+1."""
        terms: dict[str, Callable[[], Array]] = {
            "dp": lambda: p_next - p, "dp_res": lambda: p_next - p - v * dt,
            "dv": lambda: v_next - v}
        return np.concatenate([terms[t]() for t in self.outputs], axis=-1)

    def next_state(self, p: Array, v: Array, y: Array, dt: float) -> tuple[Array, Array]:
        """Predicted p(k+1), v(k+1) from a prediction y; without dv, v(k+1) = dp / Δ."""
        o = self.outputs  # the first output is the position term, dp or dp_res
        p_next = p + y[..., :3] if o[0] == "dp" else p + v * dt + y[..., :3]
        if "dv" in o:
            i = 3 * o.index("dv")
            return p_next, v + y[..., i:i + 3]
        return p_next, (p_next - p) / dt


FEATURE_SETS: Mapping[str, FeatureSet] = {fs.name: fs for fs in (
    FeatureSet("paper", ("dr", "drv"), ("dp",),
               "the paper's 6-D input [r(k+1), r_v(k+1)] - [p(k), v(k)] and target p(k+1) - p(k)"),
    FeatureSet("paper_residual", ("dr", "drv", "v"), ("dp_res",),
               "the paper's input plus v(k); residual target p(k+1) - p(k) - v(k) Δ"),
    FeatureSet("state", ("dr", "drv", "v", "a", "dr_prev", "drv_prev"), ("dp_res", "dv"),
               "state-complete: v, measured a, the previous command; residual p and v targets"),
    FeatureSet("state_ref", ("dr", "drv", "v", "a", "dr_prev", "drv_prev", "ref_a"),
               ("dp_res", "dv"), "state plus the reference's acceleration a_d(k+1)"),
)}


def feature_set(name: str) -> FeatureSet:
    if name not in FEATURE_SETS:
        raise ValueError(f"unknown feature set {name!r} (known: {', '.join(FEATURE_SETS)})")
    return FEATURE_SETS[name]


def measured_acceleration(v: Array, dt: float) -> Array:
    """a(k) = (v(k) - v(k-1)) / Δ along axis 0; a(0) = 0."""
    a = np.zeros_like(v)
    a[1:] = (v[1:] - v[:-1]) / dt
    return a


def flight_samples(fs: FeatureSet, p: Array, v: Array, sp: Array, sp_v: Array, ref_a: Array,
                   dt: float) -> tuple[Array, Array]:
    """All (x, y) pairs of one flight. Arrays are per step k = 0..n-1; sp[k] is the setpoint
    sent at step k (targets k+1). Samples k = 1..n-2: each needs k-1 and k+1."""
    n = len(p)
    if n < 3:
        return np.empty((0, fs.n_in)), np.empty((0, fs.n_out))
    a = measured_acceleration(v, dt)
    k = np.arange(1, n - 1)
    s = StepInputs(p[k], v[k], a[k], sp[k], sp_v[k], sp[k - 1], sp_v[k - 1], ref_a[k])
    return fs.x(s), fs.y(p[k], v[k], p[k + 1], v[k + 1], dt)
