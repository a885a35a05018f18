"""How well each predictor foresees held-out faults: one-step and H-step position errors.

Offline (flies the SITL batch mode). A test flight is a scenario flown uncorrected; every
adaptive predictor adapts on its first K samples (as in flight) and is scored on the rest.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import numpy.typing as npt

from companion.learning.features import flight_samples, measured_acceleration
from companion.learning.model import Model
from companion.learning.rollout import rollout
from companion.scenarios import Scenario
from sitl.batch import Setpoints, fly, make_engine
from sitl.estimate import parse_estimate

Array = npt.NDArray[np.float64]
TaskData = list[list[tuple[Array, Array]]]


@dataclass(frozen=True)
class TestFlight:
    """Per-step arrays of one flight (k = 0..n-1); sp[k] is the setpoint sent at k."""

    name: str
    p: Array
    v: Array
    sp: Array
    sp_v: Array
    ref_a: Array
    dt: float


def fly_scenario(s: Scenario, *, fc: str, vehicle: str = "hummingbird", rate_hz: float = 20.0,
                 hold_s: float = 1.0, offset: Array | None = None,
                 estimate: str = "ideal", estimate_seed: int = 0) -> TestFlight:
    """The scenario's mission flown uncorrected (the FC tracks p_d(k+1), v_d(k+1)), recorded as
    the vehicle records it: through the `estimate` profile (`ideal`: the truth), each sample
    the estimate of the state at the time it was valid, as the flight's predictor sees it."""
    traj = s.mission.trajectory()
    start = traj.position(0.0) + (0.0 if offset is None else offset)
    engine = make_engine([s.faults], vehicle=vehicle, fc=fc, start=start)
    profile = parse_estimate(estimate)
    if not profile.ideal:
        engine.set_estimate(profile, seed=estimate_seed)

    def ref(t: float) -> Setpoints:
        p, v, _ = traj.sample(t)
        return Setpoints(position=p, velocity=v)

    h = fly(engine, reference=ref, duration_s=traj.duration + hold_s, setpoint_rate_hz=rate_hz)
    t_next = h.t[:-1] + h.dt
    nan = np.full((1, 3), np.nan)
    p, v = h.position, h.velocity
    if not profile.ideal:
        assert h.estimate_position is not None
        assert h.estimate_velocity is not None
        p, v = h.estimate_position, h.estimate_velocity
    return TestFlight(s.name, p[:, 0], v[:, 0],
                      np.vstack([h.setpoint_position[:, 0], nan]),
                      np.vstack([h.setpoint_velocity[:, 0], nan]),
                      np.vstack([traj.sample(t_next)[2], nan]), h.dt)


@dataclass(frozen=True)
class Errors:
    one_step_cm: float
    rollout_cm: float


def windows(f: TestFlight, k: int, horizon: int, span: int) -> list[tuple[int, npt.NDArray[np.intp]]]:
    """Adaptation windows: adapt on steps w..w+K-1, score steps w+K..w+K+span-1 (within reach
    of the horizon). The first window (w = 1) is the in-flight protocol; later ones repeat it
    along the flight, so that a comparison does not rest on one second of data."""
    out: list[tuple[int, npt.NDArray[np.intp]]] = []
    w = 1
    while True:
        ks = np.arange(w + k, min(w + k + span, len(f.p) - horizon))
        if len(ks) < span // 2:
            return out
        out.append((w, ks))
        w += span


def naive_errors(f: TestFlight, ks: npt.NDArray[np.intp], horizon: int) -> dict[str, Errors]:
    """Zero-motion (p stays) and constant-velocity (p + v Δ h) predictors on steps ks."""
    out = {}
    for name, vel in (("zero-motion", 0.0), ("constant-velocity", 1.0)):
        one = np.linalg.norm(f.p[ks] + vel * f.v[ks] * f.dt - f.p[ks + 1], axis=1)
        roll = np.linalg.norm(f.p[ks] + vel * f.v[ks] * f.dt * horizon - f.p[ks + horizon], axis=1)
        out[name] = Errors(100 * float(one.mean()), 100 * float(roll.mean()))
    return out


def model_errors(model: Model, f: TestFlight, horizon: int, ks: npt.NDArray[np.intp]) -> Errors:
    """One-step and horizon-step position errors of `model` on steps ks of flight f."""
    fs = model.features
    x, _ = flight_samples(fs, f.p, f.v, f.sp, f.sp_v, f.ref_a, f.dt)  # samples k = 1..n-2
    rows = ks - 1
    pred_p, _ = fs.next_state(f.p[ks], f.v[ks], model.predict(x[rows]), f.dt)
    one = np.linalg.norm(pred_p - f.p[ks + 1], axis=1)
    a = measured_acceleration(f.v, f.dt)
    steps = ks[:, None] + np.arange(horizon)[None, :]
    roll_p, _ = rollout(model, f.p[ks], f.v[ks], a[ks], f.sp[ks - 1], f.sp_v[ks - 1], f.sp[steps],
                        f.sp_v[steps], f.ref_a[steps])
    roll = np.linalg.norm(roll_p[:, -1] - f.p[ks + horizon], axis=1)
    return Errors(100 * float(one.mean()), 100 * float(roll.mean()))


def adapt_on_flight(model: Model, f: TestFlight, k: int, start: int = 1) -> Model:
    """The in-flight adaptation on K consecutive samples from step `start` (1 = the first)."""
    x, y = flight_samples(model.features, f.p, f.v, f.sp, f.sp_v, f.ref_a, f.dt)
    return model.adapt(x[start - 1:start - 1 + k], y[start - 1:start - 1 + k])


def mean_errors(errors: list[Errors]) -> Errors:
    return Errors(float(np.mean([e.one_step_cm for e in errors])),
                  float(np.mean([e.rollout_cm for e in errors])))


def split_validation(data: TaskData, every: int = 5) -> tuple[TaskData, TaskData]:
    """Every `every`-th flight of each task (at least one left for training) for validation."""
    train, val = [], []
    for task in data:
        n = min(every, len(task))  # a task of 2 to 4 flights still gives one to validation
        held = [f for i, f in enumerate(task) if n > 1 and i % n == n - 1]
        kept = [f for i, f in enumerate(task) if not (n > 1 and i % n == n - 1)]
        train.append(kept)
        val.append(held)
    return train, val


def adaptation_loss(model: Model, data: TaskData, k: int, episodes: int, seed: int,
                    span: int = 60) -> float:
    """Mean post-adaptation MSE (standardized) over episodes of `data`: adapt on K consecutive
    samples, score the `span` samples after them (the time an adaptation serves in flight)."""
    rng = np.random.default_rng(seed)
    flights = [f for task in data for f in task if len(f[0]) > k + span // 2]
    if not flights:
        raise ValueError(f"no validation flight longer than {k + span // 2} samples")
    total = 0.0
    for _ in range(episodes):
        x, y = flights[int(rng.integers(len(flights)))]
        start = int(rng.integers(0, len(x) - k - span // 2))
        adapted = model.adapt(x[start:start + k], y[start:start + k])
        end = start + k + span
        err = (adapted.predict(x[start + k:end]) - y[start + k:end]) / model.y_std
        total += float(np.mean(err * err))
    return total / episodes


def tune_adaptation(model: Model, val: TaskData, k: int, mode: str, *, seed: int = 0,
                    episodes: int = 100, span: int = 60) -> Model:
    """Pick alpha (gradient) or λ (closed form) on validation flights of training tasks."""
    key = "alpha" if mode == "gradient" else "ridge_lambda"
    grid: Sequence[float] = ((0.001, 0.003, 0.01, 0.03, 0.1) if mode == "gradient"
                             else (0.03, 0.3, 3.0, 30.0, 300.0, 3000.0))
    best, best_loss = model, float("inf")
    for value in grid:
        changes: dict[str, Any] = {"mode": mode, key: value}
        cand = replace(model, adaptation=replace(model.adaptation, **changes))
        with np.errstate(over="ignore", invalid="ignore"):  # a too-large step diverges: inf loss
            loss = adaptation_loss(cand, val, k, episodes, seed, span)
        if loss < best_loss:
            best, best_loss = cand, loss
    return best
