"""Feature sets: what the network sees of a step and what it predicts.

Step k is one setpoint period Δ. At step k the companion knows the state p(k), v(k), the
setpoint r(k+1), r_v(k+1) it is about to send (the paper's p_d(k+1), v_d(k+1) before a
correction), the previous one r(k), r_v(k), and the reference's acceleration a_d(k+1). The
measured acceleration is a(k) = (v(k) - v(k-1)) / Δ, from telemetry alone.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

Array = npt.NDArray[np.float64]

# Input terms, each 3-D, computed from one step's quantities.
INPUT_TERMS = ("dr", "drv", "v", "a", "dr_prev", "drv_prev", "ref_a")
# Output terms: dp = p(k+1) - p(k); dp_res = dp - v(k) Δ; dv = v(k+1) - v(k).
OUTPUT_TERMS = ("dp", "dp_res", "dv")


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

    @property
    def predicts_velocity(self) -> bool:
        return "dv" in self.outputs

    def x(self, s: StepInputs) -> Array:
        """(N, n_in) network inputs."""
        terms: dict[str, Callable[[], Array]] = {
            "dr": lambda: s.sp - s.p, "drv": lambda: s.sp_v - s.v, "v": lambda: s.v,
            "a": lambda: s.a, "dr_prev": lambda: s.prev_sp - s.p,
            "drv_prev": lambda: s.prev_sp_v - s.v, "ref_a": lambda: s.ref_a,
        }
        return np.concatenate([terms[t]() for t in self.inputs], axis=-1)

    def y(self, p: Array, v: Array, p_next: Array, v_next: Array, dt: float) -> Array:
        """(N, n_out) targets from the state at k and k+1."""
        terms: dict[str, Callable[[], Array]] = {
            "dp": lambda: p_next - p, "dp_res": lambda: p_next - p - v * dt,
            "dv": lambda: v_next - v}
        return np.concatenate([terms[t]() for t in self.outputs], axis=-1)

    def next_state(self, p: Array, v: Array, y: Array, dt: float) -> tuple[Array, Array]:
        """Predicted p(k+1), v(k+1) from a prediction y; without dv, v(k+1) = dp / Δ."""
        parts = dict(zip(self.outputs, np.split(y, len(self.outputs), axis=-1), strict=True))
        p_next = p + parts["dp"] if "dp" in parts else p + v * dt + parts["dp_res"]
        v_next = v + parts["dv"] if "dv" in parts else (p_next - p) / dt
        return p_next, v_next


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
