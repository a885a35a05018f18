"""Closed-loop runs in the SITL batch mode: every variant's Tracker steering its own vehicle.

All variants and all perturbed runs of one flight share one engine (one row each), so that the
physics of the comparison is one batched computation; the Trackers step one by one, as in flight.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from companion.config import Method, TrackerConfig
from companion.evaluation.variants import Models, Variant, build_tracker
from companion.scenarios import Scenario
from companion.tracker import Command, InlineRelearning, StepDriver, Tracker
from companion.trajectory import Trajectory
from sitl.batch import Setpoints, fly, make_engine, substeps
from sitl.engine import Engine
from sitl.estimate import IDEAL, EstimateProfile
from sitl.faults import Fault
from sitl.fcparams import FCProfile

Array = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Flight:
    """A trajectory flown under faults: a test scenario or a tuning flight."""

    name: str
    trajectory: Trajectory
    faults: tuple[Fault, ...]
    family: str  # thrust, bias or wind: picks the paper's model
    correct_z: bool = True
    obstacles: tuple[tuple[Array, float], ...] = ()


def scenario_flight(s: Scenario) -> Flight:
    return Flight(s.name, s.mission.trajectory(), s.faults, s.family, s.correct_z,
                  tuple(s.mission.obstacles_ned()))


@dataclass
class Run:
    """One vehicle's flight under one variant."""

    variant: str
    index: int  # which perturbed start
    t: Array  # (K+1,) s
    p: Array  # (K+1, 3) m
    v: Array  # (K+1, 3) m/s
    r: Array  # (K, 3) the position setpoints sent
    r_v: Array  # (K, 3) the velocity setpoints sent
    c: Array  # (K, 3) corrections
    prediction: Array  # (K, 3) p~(k+1), NaN where none
    validation: Array  # (K, 3) p~_r(k+1)
    relearn_at: list[int]  # steps at which a relearn was installed
    step_s: Array  # (K,) Tracker compute per step, s (relearning excluded)
    relearn_s: list[float] = field(default_factory=list)
    fallbacks: int = 0
    training_p: Array | None = None  # positions of the samples of the last (re)adaptation
    p_est: Array | None = None  # (K, 3) the estimate the Tracker was given at each step
    est_err: Array | None = None  # (K+1, 3) estimate minus truth at t[k] (local frame), m
    d: Array | None = None  # (K, 3) the Tracker's observed deviation d(k), from p_est, m


@dataclass
class _Driver:
    variant: Variant
    tracker: Tracker
    steps: StepDriver
    relearning: InlineRelearning
    commands: list[Command] = field(default_factory=list)
    step_s: list[float] = field(default_factory=list)
    relearn_at: list[int] = field(default_factory=list)


@dataclass(frozen=True)
class RowSpec:
    """One vehicle of a batched engine: a flight flown under a variant from a start."""

    flight: Flight
    variant: Variant
    method: Method
    start: Array  # (3,) m, NED
    seed: int  # the variant's own randomness (random_init)
    index: int  # the run's number among its flight's perturbed starts
    estimate: EstimateProfile = IDEAL  # what the autopilot and the Tracker see of the state
    estimate_seed: int = 0  # the estimate's noise: the same for every variant of a start


def perturbed_starts(traj: Trajectory, runs: int, perturb_m: float, seed: int) -> Array:
    """`runs` starts about the trajectory's first point, normal with perturb_m per axis (m)."""
    rng = np.random.default_rng(seed)
    return np.asarray(traj.position(0.0)[None] + rng.normal(0.0, perturb_m, (runs, 3)))


def fly_variants(flight: Flight, fc: str, variants: list[tuple[Variant, Method]], *,
                 cfg: TrackerConfig, models: Models, runs: int = 8, perturb_m: float = 0.001,
                 seed: int = 0, hold_s: float = 1.0, vehicle: str = "hummingbird",
                 estimate: EstimateProfile = IDEAL, relearn_delay_steps: int = 0,
                 autopilot: FCProfile | None = None) -> list[Run]:
    """Fly `runs` perturbed starts of `flight` under every variant; deterministic for a seed.

    The perturbation (about perturb_m per axis, normal) and the estimate's errors are the same
    for every variant, so that the variants are compared on the same eight starts.
    """
    starts = perturbed_starts(flight.trajectory, runs, perturb_m, seed)
    specs = [RowSpec(flight, v, method, starts[i], seed + i, i, estimate, 7919 * seed + i)
             for v, method in variants for i in range(runs)]
    return fly_rows(specs, fc, cfg=cfg, models=models, hold_s=hold_s, vehicle=vehicle,
                    relearn_delay_steps=relearn_delay_steps, autopilot=autopilot)


def fly_rows(specs: list[RowSpec], fc: str, *, cfg: TrackerConfig, models: Models,
             hold_s: float = 1.0, vehicle: str = "hummingbird",
             relearn_delay_steps: int = 0, autopilot: FCProfile | None = None) -> list[Run]:
    """Fly every spec as one row of one batched engine, each steered by its own Tracker.

    The vehicles fly the FC profile `fc` names, or `autopilot` where given: gains the models
    and the methods (chosen by `fc`) were not made for, as a user's tuned PX4 would be.

    Each Tracker is driven by the flight's own step driver with relearning in line; a relearn
    asked at step k is installed at step k + relearn_delay_steps (0: before that step's
    command; 1: the flight's delay, companion/tracker/driver.py).

    The engine flies the longest trajectory plus hold_s; rows whose trajectory is shorter hold
    its end (their metrics then include that hover: batch flights of one duration together).
    """
    n_rows = len(specs)
    # each vehicle starts at its flight's start in its own local frame, as a live flight does
    # once it has flown there: where a profile draws an origin offset (gnss, px4-sih), the true
    # start is the start less that offset (else the first seconds close a jump of the offset,
    # up to half a metre, that no method causes; a profile without one draws zero)
    start = np.array([s.start - s.estimate.origin(s.estimate_seed) for s in specs])
    engine: Engine = make_engine([s.flight.faults for s in specs], vehicle=vehicle,
                                 fc=autopilot if autopilot is not None else fc, start=start)
    for row, s in enumerate(specs):
        if not s.estimate.ideal:
            engine.set_estimate(s.estimate, rows=[row], seed=s.estimate_seed)
    n_sub = substeps(engine, cfg.rate_hz)
    drivers = []
    for row, s in enumerate(specs):
        fl = s.flight
        tr = build_tracker(s.variant, s.method, cfg, fl.trajectory, family=fl.family, fc=fc,
                           correct_z=fl.correct_z, models=models, engine=engine, row=row,
                           substeps=n_sub, seed=s.seed)
        inline = InlineRelearning()
        drivers.append(_Driver(s.variant, tr, StepDriver(tr, inline, relearn_delay_steps), inline))

    p_est = []

    def steer(k: int, e: Engine) -> Setpoints:
        # the Trackers see what a companion receives: the published estimate, as old as it is
        pos, vel, valid = e.estimate_position, e.estimate_velocity, e.estimate_time
        p_est.append(pos.copy())
        r = np.empty((n_rows, 3))
        rv = np.empty((n_rows, 3))
        for row, drv in enumerate(drivers):
            start = time.perf_counter()
            stepped = drv.steps.step(e.t, pos[row], vel[row], age_s=e.t - float(valid[row]))
            cmd = stepped.command
            drv.step_s.append(time.perf_counter() - start - stepped.submit_s)  # no relearning
            if stepped.relearned:
                drv.relearn_at.append(k)
            drv.commands.append(cmd)
            r[row], rv[row] = cmd.r, cmd.r_v
        return Setpoints(position=r, velocity=rv)

    duration = max(s.flight.trajectory.duration for s in specs) + hold_s
    h = fly(engine, steer, duration_s=duration, setpoint_rate_hz=cfg.rate_hz)
    # scored on the truth, in the vehicle's local frame: the mission is flown about the local
    # origin, which lies where the estimate had its first fix (zero but under gnss-like profiles)
    true_p = h.position + engine.origin[None]
    assert h.estimate_position is not None
    est_err = h.estimate_position - true_p
    out = []
    for row, drv in enumerate(drivers):
        cmds = drv.commands
        tr = drv.tracker
        x_train = true_p[tr.training_steps, row] if len(tr.training_steps) else None
        out.append(Run(drv.variant.name, specs[row].index, h.t, true_p[:, row], h.velocity[:, row],
                       np.array([c.r for c in cmds]), np.array([c.r_v for c in cmds]),
                       np.array([c.c for c in cmds]),
                       np.array([c.prediction for c in cmds]),
                       np.array([c.validation for c in cmds]), drv.relearn_at,
                       np.array(drv.step_s), list(drv.relearning.seconds), tr.fallbacks, x_train,
                       np.array(p_est)[:, row], est_err[:, row], np.array([c.d for c in cmds])))
    return out
