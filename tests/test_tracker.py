"""The Tracker's equations against values worked by hand, its safeguards, and its invariants."""

from __future__ import annotations

import math
import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from typing import Literal

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.config import Gains, Lookahead, Method, Monitor, TrackerConfig, load_tracker_config
from companion.learning.features import StepInputs
from companion.learning.model import Model, load_model
from companion.tracker import (
    Command,
    InlineRelearning,
    Now,
    Relearned,
    RelearnJob,
    StepDriver,
    Tracker,
    relearn,
)
from companion.tracker.laws import clamp_norm, lookahead_step, pid
from companion.tracker.predictor import ModelPredictor
from companion.trajectory import through
from mtcommon.data import params_dir

DT = 0.05
# a straight line at a constant 1 m/s along north, 1 m up: p_d(t) = [t, 0, -1]
LINE = through([[0, 0, -1], [10, 0, -1]], durations=[10.0], start_velocity=[1, 0, 0],
               end_velocity=[1, 0, 0])


@dataclass
class Offset:
    """A predictor that says: the vehicle lands on the setpoint plus a fixed offset."""

    offset: np.ndarray

    def rollout(self, now: Now, sp: np.ndarray, sp_v: np.ndarray, ref_a: np.ndarray) -> np.ndarray:
        out: np.ndarray = sp + self.offset
        return out


def cfg(**limits: float) -> TrackerConfig:
    base = load_tracker_config()
    big = {"correction_max_m": 100.0, "correction_speed_max_m_s": 1e4, "integral_max_m": 100.0,
           "speed_max_m_s": 1e4, "prediction_jump_max_m": 100.0}
    big.update(limits)
    return base.model_copy(update={"limits": base.limits.model_copy(update=big)})


def paper(kp: float = 1.0, ki: float = 0.1, kd: float = 0.5) -> Method:
    return Method(law="paper", gains=Gains(kp=kp, ki=ki, kd=kd), velocity="difference",
                  monitor=Monitor(delta_m=0.02))


def test_line_is_what_the_hand_calculations_assume() -> None:
    p, v, _ = LINE.sample(np.array([0.0, 0.05, 3.3]))
    assert np.allclose(p, np.array([[0, 0, -1], [0.05, 0, -1], [3.3, 0, -1]]))
    assert np.allclose(v, [1, 0, 0])


def test_paper_law_step_by_step() -> None:
    tr = Tracker(LINE, paper(), cfg(), predictor=Offset(np.array([0, 0.1, 0])))
    tr.observe(0.0, [0.0, 0.02, -1.0], [1.0, 0, 0])
    c0 = tr.command()
    # d(0) = closest - p = (0, -0.02, 0); p~(1) = p_d(1) + (0, 0.1, 0) = (0.05, 0.1, -1)
    # d~(1) = (0.05, 0, -1) - p~(1) = (0, -0.1, 0)
    # c = kp d~ + kd (d~ - d(0)) + ki (d(0) + d~) = -0.1 + 0.5 (-0.08) + 0.1 (-0.12) = -0.152
    assert np.allclose(c0.d, [0, -0.02, 0])
    assert np.allclose(c0.prediction, [0.05, 0.1, -1])
    assert np.allclose(c0.c, [0, -0.152, 0])
    assert np.allclose(c0.r, [0.05, -0.152, -1])
    assert np.allclose(c0.validation, c0.r + [0, 0.1, 0])  # p~_r(1): the same model under r
    assert c0.valid is None  # nothing to check yet
    # step 1: the vehicle lands 2 mm from p~_r(1): valid. d(1) = (0, 0.05, 0), sum d = 0.03
    tr.observe(DT, [0.05, -0.05, -1.0], [1.0, 0, 0])
    c1 = tr.command()
    assert c1.valid is True
    # c = -0.1 + 0.5 (-0.1 - 0.05) + 0.1 (0.03 - 0.1) = -0.182
    assert np.allclose(c1.c, [0, -0.182, 0])
    # r_v(2) = (r(2) - r(1)) / dt = ((0.1, -0.182) - (0.05, -0.152)) / 0.05 = (1, -0.6)
    assert np.allclose(c1.r_v, [1.0, -0.6, 0.0])
    # step 2: 28 cm from p~_r(2): the model is invalid (delta 2 cm)
    tr.observe(2 * DT, [0.1, 0.2, -1.0], [1.0, 0, 0])
    assert tr.command().valid is False


def test_non_learned_rule_on_the_observed_deviation() -> None:
    m = Method(law="observed", gains=Gains(kp=2.0, ki=0.5, kd=0.25))
    tr = Tracker(LINE, m, cfg())
    tr.observe(0.0, [0.0, 0.1, -1.0], [1, 0, 0])
    c0 = tr.command()
    # d(0) = (0, -0.1, 0); d(-1) = 0: c = 2 (-0.1) + 0.25 (-0.1) + 0.5 (-0.1) = -0.275
    assert np.allclose(c0.c, [0, -0.275, 0])
    assert c0.prediction.shape == (3,)
    assert np.isnan(c0.prediction).all()
    tr.observe(DT, [0.05, 0.04, -0.98], [1, 0, 0])
    c1 = tr.command()
    # d(1) = (0, -0.04, -0.02); sum = (0, -0.14, -0.02)
    expected = 2 * np.array([0, -0.04, -0.02]) + 0.25 * np.array([0, 0.06, -0.02]) \
        + 0.5 * np.array([0, -0.14, -0.02])
    assert np.allclose(c1.c, expected)


def test_pid_and_lookahead_step_by_hand() -> None:
    g = Gains(kp=1.5, ki=0.2, kd=0.3)
    assert np.allclose(pid(np.array([1.0, 0, 0]), np.array([0.5, 0, 0]), np.array([2.0, 0, 0]), g),
                       [1.5 + 0.3 * 0.5 + 0.4, 0, 0])
    p_d = np.zeros((4, 3))
    expected = np.array([[9, 9, 9], [9, 9, 9], [0.1, 0, 0], [0.3, 0, 0]])  # first half ignored
    c = lookahead_step(np.array([0.0, 0.01, 0]), p_d, expected, np.array([0, 0, 0.05]),
                       np.array([1.0, 1.0, 0.0]), 0.5, 0.2)
    # e = -(0.1 + 0.3) / 2 = -0.2 on north; ki d = 0.01 on down, masked away
    assert np.allclose(c, [-0.1, 0.01, 0.0])
    # the vehicle has been landing 0.1 m north of the forecasts: e = -0.2 - 0.1
    c = lookahead_step(np.array([0.0, 0.01, 0]), p_d, expected, np.array([0, 0, 0.05]),
                       np.array([1.0, 1.0, 0.0]), 0.5, 0.2, bias=np.array([0.1, 0, 0]))
    assert np.allclose(c, [-0.15, 0.01, 0.0])
    # `averaged: horizon` (first=0): every step counts, e = -(0.6 + 0.6 + 0.1 + 0.3) / 4
    early = np.array([[0.6, 0, 0], [0.6, 0, 0], [0.1, 0, 0], [0.3, 0, 0]])
    c = lookahead_step(np.zeros(3), p_d, early, np.zeros(3), np.ones(3), 0.5, 0.2, first=0)
    assert np.allclose(c, [-0.2, 0.0, 0.0])
    c = lookahead_step(np.zeros(3), p_d, early, np.zeros(3), np.ones(3), 0.5, 0.2)
    assert np.allclose(c, [-0.1, 0.0, 0.0])  # the second half alone
    assert np.allclose(clamp_norm(np.array([3.0, 4.0, 0]), 1.0), [0.6, 0.8, 0])


def test_no_correction_on_z_when_told() -> None:
    tr = Tracker(LINE, paper(), cfg(), predictor=Offset(np.array([0, 0.1, 0.1])), correct_z=False)
    tr.observe(0.0, [0, 0, -0.9], [1, 0, 0])
    c = tr.command()
    assert c.c[2] == 0.0
    assert c.c[1] != 0.0


def model() -> object:
    return load_model(params_dir() / "models" / "paper-table1-pd")


def fly_line(tr: Tracker, steps: int, side: float = 0.03, start: int = 0) -> list[Command]:
    out = []
    driver = StepDriver(tr, InlineRelearning(), install_delay_steps=0)  # relearn in line
    for k in range(start, start + steps):
        t = k * DT
        out.append(driver.step(t, LINE.position(t) + [0, side, 0], [1.0, 0, 0]).command)
    return out


def test_integral_starts_when_correcting_starts_and_is_clamped() -> None:
    c = cfg(integral_max_m=0.05)
    tr = Tracker(LINE, paper(ki=0.5), c, model=model())  # type: ignore[arg-type]
    # samples need a(k), so the first is step 1's, complete when p(2) arrives: K samples exist
    # at step K + 1, and the first correction is sent then
    cmds = fly_line(tr, c.support_k + 2)
    for cmd in cmds[:-1]:
        assert cmd.phase == "collecting"  # uncorrected while the first K samples are collected
        assert np.array_equal(cmd.r, cmd.p_d)
        assert np.array_equal(cmd.r_v, cmd.v_d)
    assert cmds[-1].phase == "correcting"
    # the integral holds only the steps since correcting started (a prototype dumped all of
    # the uncorrected steps' deviation into c at once), and never more than integral_max / ki
    assert np.allclose(tr._integral, 0.0)
    fly_line(tr, 1, start=c.support_k + 2)
    assert np.allclose(tr._integral, [0, -0.03, 0])
    fly_line(tr, 60, start=c.support_k + 3)
    assert 0.5 * np.linalg.norm(tr._integral) <= 0.05 + 1e-12


def test_caps_on_the_correction_and_the_velocity() -> None:
    c = cfg(correction_max_m=0.3, correction_speed_max_m_s=0.5, speed_max_m_s=2.0)
    tr = Tracker(LINE, paper(kp=3.0), c, predictor=Offset(np.array([0, 5.0, 0])))
    prev = np.zeros(3)
    for k in range(40):
        tr.observe(k * DT, LINE.position(k * DT) + [0, 0.5, 0], [1, 0, 0])
        cmd = tr.command()
        assert np.linalg.norm(cmd.c) <= 0.3 + 1e-12
        assert np.linalg.norm(cmd.c - prev) <= 0.5 * DT + 1e-12  # no step in the reference
        assert np.linalg.norm(cmd.r_v) <= 2.0 + 1e-12
        prev = cmd.c
    assert np.linalg.norm(prev) == pytest.approx(0.3)


@pytest.mark.parametrize("bad", [np.nan, np.inf, 1e3])
def test_guard_falls_back_on_nan_infinite_or_absurd_predictions(bad: float) -> None:
    tr = Tracker(LINE, paper(), cfg(prediction_jump_max_m=0.5),
                 predictor=Offset(np.array([0, bad, 0])))
    tr.observe(0.0, [0, 0.02, -1], [1, 0, 0])
    cmd = tr.command()
    assert cmd.fallback
    assert np.array_equal(cmd.c, np.zeros(3))  # the uncorrected reference
    assert np.isfinite(cmd.r).all()
    assert np.isfinite(cmd.r_v).all()
    assert tr.fallbacks == 1


def test_nan_telemetry_flies_uncorrected_and_learns_nothing() -> None:
    tr = Tracker(LINE, paper(), cfg(), model=model())  # type: ignore[arg-type]
    fly_line(tr, 5)
    n = len(tr.history) if tr.history is not None else 0
    tr.observe(5 * DT, [np.nan, 0, -1], [1, 0, 0])
    cmd = tr.command()
    assert np.isfinite(cmd.r).all()
    assert np.allclose(cmd.c, 0.0)
    fly_line(tr, 1, start=6)
    assert tr.history is not None  # the glitch gave no sample
    assert len(tr.history) == n


def test_monitor_triggers_relearning_and_the_history_stays_bounded() -> None:
    c = load_tracker_config()
    c = c.model_copy(update={"history_window": 30})
    tr = Tracker(LINE, paper(), c, model=model())  # type: ignore[arg-type]
    k = c.support_k + 2
    fly_line(tr, k)
    assert tr.ready
    # the vehicle jumps 30 cm away from what the model expected: s = 0, relearn
    assert tr.observe(k * DT, LINE.position(k * DT) + [0, 0.3, 0], [1, 0, 0])
    tr.command()
    fly_line(tr, 40, start=k + 1)  # the evaluator's loop relearns in line when due
    assert tr.relearns >= 1
    assert tr.history is not None
    assert len(tr.history) == 30
    job = tr.relearn_job()
    assert len(job.x) == 30
    assert job.k == c.support_k
    assert (np.diff(job.steps) > 0).all()  # oldest first


@settings(max_examples=30, deadline=None)
@given(kp=st.floats(0.0, 3.0), ki=st.floats(0.0, 1.5), kd=st.floats(0.0, 0.5),
       t0=st.floats(0.0, 8.0))
def test_no_correction_when_the_prediction_equals_the_path(kp: float, ki: float, kd: float,
                                                          t0: float) -> None:
    tr = Tracker(LINE, paper(kp, ki, kd), cfg(), predictor=Offset(np.zeros(3)))
    for k in range(10):
        t = t0 + k * DT
        tr.observe(t, LINE.position(t), [1.0, 0, 0])
        cmd = tr.command()
        assert np.allclose(cmd.c, 0.0, atol=1e-9)
        assert np.allclose(cmd.r, LINE.position(t + DT), atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(offset=st.lists(st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                                 st.floats(-10.0, 10.0)), min_size=3, max_size=3),
       side=st.floats(-2.0, 2.0), kp=st.floats(0.0, 3.0), law=st.sampled_from(["paper", "lookahead"]))
def test_the_output_is_always_bounded_and_finite(offset: list[float], side: float, kp: float,
                                                 law: str) -> None:
    base = load_tracker_config()
    m = base.method("best") if law == "lookahead" else paper(kp=kp)
    m = m.model_copy(update={"gains": Gains(kp=kp, ki=0.5, kd=0.5)})
    lim = base.limits
    tr = Tracker(LINE, m, base, predictor=Offset(np.array(offset, dtype=float)))
    prev = np.zeros(3)
    for k in range(8):
        tr.observe(k * DT, LINE.position(k * DT) + [0, side, 0], [1.0, 0, 0])
        cmd = tr.command()
        assert np.isfinite(cmd.r).all()
        assert np.isfinite(cmd.r_v).all()
        assert np.linalg.norm(cmd.c) <= lim.correction_max_m + 1e-9
        assert np.linalg.norm(cmd.c - prev) <= lim.correction_speed_max_m_s * DT + 1e-9
        assert np.linalg.norm(cmd.r_v) <= lim.speed_max_m_s + 1e-9
        prev = cmd.c


def test_a_model_at_another_rate_is_refused() -> None:
    c = load_tracker_config().model_copy(update={"rate_hz": 50.0})
    with pytest.raises(ValueError, match=r"0\.05 s step"):
        Tracker(LINE, paper(), c, model=model())  # type: ignore[arg-type]


def test_a_law_with_a_predictor_needs_exactly_one_source() -> None:
    with pytest.raises(ValueError, match="exactly one"):
        Tracker(LINE, paper(), cfg())


class ThreadRelearning:
    """A worker thread behind the driver's Relearning interface (the flight's is a process)."""

    available = True

    def __init__(self, pool: ThreadPoolExecutor) -> None:
        self.pool = pool

    def submit(self, meta_model: Model, job: RelearnJob) -> Future[Relearned]:
        return self.pool.submit(relearn, meta_model, job)

    def failed(self, error: BaseException) -> None:
        raise error


def jolted(k: int) -> float:
    return 0.3 if k % 7 == 0 else 0.03  # m: jolts that invalidate the model now and then


def test_relearning_off_the_loop_is_the_same_code() -> None:
    """Flight's pattern through the one driver: the monitor asks, a worker relearns (the
    flight's is a process, a thread here), the loop keeps stepping with the old model and swaps
    the new one in when it is ready."""
    c = load_tracker_config()
    tr = Tracker(LINE, paper(), c, model=model())  # type: ignore[arg-type]
    fly_line(tr, c.support_k + 2)
    with ThreadPoolExecutor(max_workers=1) as pool:
        driver = StepDriver(tr, ThreadRelearning(pool), install_delay_steps=1)
        for k in range(c.support_k + 2, c.support_k + 60):
            step = driver.step(k * DT, LINE.position(k * DT) + [0, jolted(k), 0], [1.0, 0, 0])
            assert np.isfinite(step.command.r).all()  # never waits for the worker
            time.sleep(0.01)  # the rest of the setpoint period (shortened)
    assert tr.relearns >= 2


@pytest.mark.parametrize("delay", [0, 1, 3])
def test_the_driver_installs_a_relearn_its_delay_after_asking_and_asks_nothing_meanwhile(
        delay: int) -> None:
    c = load_tracker_config()
    tr = Tracker(LINE, paper(), c, model=model())  # type: ignore[arg-type]
    fly_line(tr, c.support_k + 2)
    inline = InlineRelearning()
    driver = StepDriver(tr, inline, install_delay_steps=delay)
    asked, installed, due_while_pending = [], [], 0
    for k in range(c.support_k + 2, c.support_k + 80):
        pending_before = driver.pending
        submits = len(inline.seconds)
        step = driver.step(k * DT, LINE.position(k * DT) + [0, jolted(k), 0], [1.0, 0, 0])
        if len(inline.seconds) > submits:
            asked.append(k)
        if step.relearned:
            installed.append(k)
        due_while_pending += step.due and pending_before and not step.relearned
    assert len(asked) >= 3
    assert installed == [k + delay for k in asked][:len(installed)]  # each exactly its delay
    assert len(installed) >= len(asked) - 1  # at most the last one still pending
    assert tr.relearns == len(installed)
    if delay == 3:  # the case the first assert guards occurred: the monitor asked meanwhile
        assert due_while_pending > 0


@pytest.mark.parametrize(("ages", "lag_early", "lag_at_end"), [
    ([0.0] + [0.05] * 40, 1, 1),  # a delayed stream whose first sample came fresh
    ([0.05] * 41, 1, 1),
    ([0.0] * 41, 0, 0),
    ([0.0] + [0.1] * 40, 2, 2),
])
def test_the_lag_follows_a_constant_delay_from_the_first_steps(ages: list[float],
                                                               lag_early: int,
                                                               lag_at_end: int) -> None:
    """The lag is known by the sixth sample, not a second later: the model adapts on the
    first K = 20 samples, which must pair each state with the setpoint that drove it (an
    exponential mean seeded with a fresh first age kept the lag at 0 through them, and best
    flew F1* PD under mocap@50ms at 1.03 cm instead of 0.56)."""
    method = load_tracker_config().method("best")
    assert method.latency == "compensate"
    t = Tracker(LINE, method, cfg(), predictor=Offset(np.zeros(3)))
    lags = []
    for k, age in enumerate(ages):
        time_s = k * DT
        t.observe(time_s, [time_s, 0.0, -1.0], [1.0, 0.0, 0.0], age_s=age)
        t.command()
        lags.append(t.lag_steps)
    assert lags[5] == lag_early
    assert lags[-1] == lag_at_end
    assert len(set(lags[5:])) == 1  # and it holds


@dataclass
class Kinematic:
    """A predictor that says: the vehicle moves at the velocity setpoint, one step each."""

    def rollout(self, now: Now, sp: np.ndarray, sp_v: np.ndarray, ref_a: np.ndarray) -> np.ndarray:
        out: np.ndarray = now.p + DT * np.cumsum(sp_v, axis=1)
        return out


@pytest.mark.parametrize("age_steps", [0.6, 1.6, 2.0])
def test_forecasts_start_at_the_states_exact_valid_time(age_steps: float) -> None:
    """A state valid a fraction of a step ago was driven partly by the setpoint before: on a
    vehicle that flies its velocity setpoint exactly, each validation prediction lands on the
    state observed L + 1 steps later (L the whole steps of its age), though the setpoint
    velocity changes every step on a curve. Taking the state as fresh misses (checked too, so
    the setpoints do change); the code before this compensation failed at 0.6 and 1.6 steps."""
    curve = through([[0, 0, -1], [5, 5, -1], [10, 0, -1]], durations=[5.0, 5.0],
                    start_velocity=[1, 0, 0], end_velocity=[1, 0, 0])
    t = Tracker(curve, load_tracker_config().method("best"), cfg(), predictor=Kinematic())
    fine = 100  # integration steps per setpoint step
    h = DT / fine
    delay = round(age_steps * fine)
    p = np.array([0.0, 0.0, -1.0])
    vel = [np.array([1.0, 0.0, 0.0])] * (delay + 1)  # the velocity flown at each fine step
    track = [p - vel[0] * h * i for i in range(delay, 0, -1)] + [p]  # positions, fine steps
    observed, predicted, naive = [], [], []
    for k in range(60):
        t.observe(k * DT, track[-1 - delay], vel[-1 - delay], age_s=delay * h)
        observed.append(track[-1 - delay])
        cmd = t.command()
        predicted.append(cmd.validation)
        naive.append(track[-1 - delay] + DT * cmd.r_v)
        for _ in range(fine):  # the vehicle flies r_v until the next step
            vel.append(cmd.r_v)
            track.append(track[-1] + h * cmd.r_v)
    lag = math.floor(age_steps)
    assert t.lag_steps == lag
    assert t.lag_fraction == pytest.approx(age_steps - lag)
    later = np.array(observed[lag + 1 + 5:])  # from the fifth step on: the log holds the age
    miss = np.abs(np.array(predicted[5:len(observed) - lag - 1]) - later).max()
    assert miss < 1e-9
    if age_steps % 1:
        naive_miss = np.abs(np.array(naive[5:len(observed) - lag - 1]) - later).max()
        assert naive_miss > 1e-5


def test_a_telemetry_stall_is_neither_learned_from_nor_corrected_by() -> None:
    """A stalled link hands the same state again, older each step (a loaded CI machine held
    telemetry 0.3 s during the first K samples, and best flew 3.1 cm on a line it flies at
    0.6-0.9). Paired with the setpoints of their grid times, such states made wrong samples:
    no sample now has a stale state as its start or its end, no validation is made from one,
    and the correction is held through the stall (before this, 7 stale samples were learned)."""
    method = load_tracker_config().method("best")
    tr = Tracker(LINE, method, load_tracker_config(),
                 model=load_model(params_dir() / "models" / "broad-state-pd"))
    p, v = np.array([0.0, 0.0, -1.0]), np.array([1.0, 0.0, 0.0])
    stall = range(10, 16)  # states 10-15 are state 9 again, 50 ms older each step
    held = (p, v, 0.0)
    cs, validations = [], []
    for k in range(40):
        if k in stall:
            hp, hv, valid_s = held
            tr.observe(k * DT, hp, hv, age_s=k * DT - valid_s)
        else:
            held = (p.copy(), v.copy(), k * DT)
            tr.observe(k * DT, p, v, age_s=0.0)
        cmd = tr.command()
        cs.append(cmd.c)
        validations.append(cmd.validation)
        v = cmd.r_v.copy()
        p = p + DT * v  # the vehicle flies its velocity setpoint
    assert tr.history is not None
    steps = set(tr.history.arrays()[2].tolist())
    # sample j pairs state j with state j + 1. State 10, one step old, is moved onto the grid
    # along its velocity (OFF_GRID_STEPS); 11-15 are off it: 10 -> 11 ends stale, 11-15
    # start stale, and 16's acceleration would come from a stale velocity
    assert not steps & set(range(10, 17)), sorted(steps)
    assert set(range(1, 10)) <= steps
    assert set(range(17, 39)) <= steps
    for k in stall[1:]:
        assert np.allclose(cs[k], cs[10], rtol=0.0, atol=1e-12)  # held (to _limit's rounding)
        assert np.isnan(validations[k]).all()
    assert not np.isnan(validations[20]).all()


def test_a_state_off_the_age_grid_by_jitter_is_moved_onto_it() -> None:
    """Telemetry sampled when it arrives: ages jitter 0-20 ms about their median. A state
    20 ms older than the grid is 2 cm behind at 1 m/s; moved along its velocity onto the
    grid, each validation prediction (a vehicle flying its velocity setpoint on a straight
    line) lands where the vehicle is at the next grid time."""
    t = Tracker(LINE, load_tracker_config().method("best"), cfg(), predictor=Kinematic())
    rng = np.random.default_rng(3)
    ages = rng.uniform(0.0, 0.02, 60)
    truth = []  # the grid age (median of the last 20) each step, as the Tracker takes it
    misses = []
    for k in range(60):
        p = np.array([k * DT - ages[k], 0.0, -1.0])  # p_d(t) = [t, 0, -1], flown exactly
        t.observe(k * DT, p, [1.0, 0.0, 0.0], age_s=float(ages[k]))
        cmd = t.command()
        grid = float(np.median(ages[max(0, k - 19):k + 1]))
        truth.append(grid)
        misses.append(abs(cmd.validation[0] - ((k + 1) * DT - grid)))
    # to the correction's own change of the velocity setpoint (under 0.1 mm); the states as
    # received, unmoved, missed by up to the jitter's 20 ms at 1 m/s (checked below)
    assert max(misses[1:]) < 1e-4
    assert (np.abs(ages - np.array(truth)) > 0.008).sum() > 5  # the ages do jitter about it


def _filtered(p: np.ndarray, v: np.ndarray, tau_s: float = 0.5) -> np.ndarray:
    """The velocities (n, 3) a Tracker with the velocity filter uses for states p, v (n, 3)."""
    method = Method(law="observed", velocity_filter_s=tau_s)
    t = Tracker(LINE, method, cfg())
    out = []
    for k in range(len(p)):
        t.observe(k * DT, p[k], v[k])
        t.command()
        out.append(t.velocity)
    return np.array(out)


def test_the_velocity_filter_passes_a_consistent_stream_and_removes_a_velocity_drift() -> None:
    """A complementary filter: velocities that are the positions' rate pass (to the trapezoid
    rule's error); a velocity error of their own, 5 cm/s here, leaves within 3 s (e^-6 of it);
    the positions' white noise (2 mm) reaches the velocity at under a third of what
    differencing the positions would give (2 mm x sqrt 2 / 50 ms = 5.7 cm/s)."""
    time_s = DT * np.arange(200)
    w = 2.0  # rad/s: a 1 m circle at 2 m/s
    p = np.stack([np.cos(w * time_s), np.sin(w * time_s), -np.ones_like(time_s)], axis=1)
    v = np.stack([-w * np.sin(w * time_s), w * np.cos(w * time_s), np.zeros_like(time_s)], axis=1)
    consistent = _filtered(p, v)
    assert np.abs(consistent - v).max() < 0.002  # |jerk| dt^2 / 12 = 1.7 mm/s
    drift = np.array([0.05, -0.05, 0.02])
    late = _filtered(p, v + drift)[60:] - consistent[60:]  # the filter is linear
    assert np.abs(late).max() < 0.05 * math.exp(-6) * 1.5
    assert np.abs(late).max() > 0.05 * math.exp(-6) * 0.5  # a low-pass, not a reset
    noise = np.random.default_rng(1).normal(0.0, 0.002, p.shape)
    err = _filtered(p + noise, v)[40:] - v[40:]
    assert err.std() < 0.33 * 0.002 * math.sqrt(2) / DT
    assert np.abs(_filtered(p, v, tau_s=0.5)[0] - v[0]).max() == 0.0  # the first state as received


def _steady_deviation(bias: str) -> float:
    """|d| over the last second of a 9 s line flown by the look-ahead, on a plant that is the
    shipped PD model itself plus a sideways drift of 2 mm per step (4 cm/s) that the model does not
    know (a fault it was not adapted to). The velocity filter is off: the plant's velocity misses
    the drift its positions show, and the filter would put it back (0.07 cm without the bias)."""
    model = load_model(params_dir() / "models" / "broad-state-pd")
    base = load_tracker_config().method("best").for_profile("pd")
    assert base.lookahead is not None
    la = base.lookahead.model_copy(update={"bias": bias, "before_k": "rule"})
    method = base.model_copy(update={"lookahead": la, "latency": "ignore", "monitor": None,
                                     "velocity_filter_s": None})
    tracker = Tracker(LINE, method, load_tracker_config(), predictor=ModelPredictor(model))
    fs = model.features
    p, v, a = np.array([0.0, 0.0, -1.0]), np.array([1.0, 0.0, 0.0]), np.zeros(3)
    prev_sp, prev_sp_v = p.copy(), v.copy()
    devs = []
    for k in range(180):
        tracker.observe(k * DT, p, v)
        cmd = tracker.command()
        devs.append(float(np.linalg.norm(cmd.d)))
        x = fs.x(StepInputs(p[None], v[None], a[None], cmd.r[None], cmd.r_v[None],
                            prev_sp[None], prev_sp_v[None], np.zeros((1, 3))))  # a_d = 0
        p1, v1 = fs.next_state(p[None], v[None], model.predict(x), DT)
        a = (v1[0] - v) / DT
        p, v = p1[0] + np.array([0.0, 0.002, 0.0]), v1[0]
        prev_sp, prev_sp_v = cmd.r, cmd.r_v
    return float(np.mean(devs[-20:]))


def test_the_measured_bias_removes_the_steady_deviation_a_wrong_model_leaves() -> None:
    """Offset-free look-ahead: driving the model's forecast error to zero leaves the model's
    own error as a steady deviation; replaying the last horizon through the model and
    comparing with what was observed measures that error, and correcting by it removes it."""
    without, measured = _steady_deviation("none"), _steady_deviation("measured")
    assert without > 0.005  # the wrong model leaves half a centimetre or more
    assert measured < 0.3 * without


def test_before_k_adapt_flies_the_model_adapted_on_the_samples_so_far() -> None:
    """before_k: adapt: from the first sample on, the look-ahead's model is the meta-model
    adapted on every sample taken so far (ridge centred on the meta-learned layer, so it fits
    them at least as well as the prior); from K on, the first K only, as before."""
    model = load_model(params_dir() / "models" / "broad-state-pd")
    base = load_tracker_config().method("best").for_profile("pd")
    assert base.lookahead is not None
    la = base.lookahead.model_copy(update={"before_k": "adapt", "bias": "none"})
    method = base.model_copy(update={"lookahead": la, "latency": "ignore", "monitor": None})
    conf = load_tracker_config()
    tracker = Tracker(LINE, method, conf, model=model)
    assert tracker.predictor is None  # nothing to adapt on yet
    k_support = conf.support_k
    p, v = np.array([0.0, 0.0, -1.0]), np.array([1.0, 0.0, 0.0])
    rng = np.random.default_rng(3)
    fitted_before_k = 0
    for k in range(k_support + 5):
        tracker.observe(k * DT, p, v)
        assert tracker.history is not None
        n = len(tracker.history)
        if 0 < n < k_support:
            assert not tracker.adapted
            assert isinstance(tracker.predictor, ModelPredictor)
            x, y, _ = tracker.history.first(n)
            own = tracker.predictor.model.predict(x)
            assert np.allclose(own, model.adapt(x, y).predict(x))  # on all n samples, in order
            assert np.sum((own - y) ** 2) <= np.sum((model.predict(x) - y) ** 2) + 1e-12
            fitted_before_k += 1
        cmd = tracker.command()
        p = cmd.r + rng.normal(0.0, 0.01, 3)  # a vehicle that follows, off by a centimetre
        v = cmd.r_v
    assert fitted_before_k >= k_support - 2
    assert tracker.adapted
    assert isinstance(tracker.predictor, ModelPredictor)
    assert tracker.history is not None
    x, y, _ = tracker.history.first(k_support)
    assert np.allclose(tracker.predictor.model.predict(x),
                       model.adapt(x, y).predict(x))  # the first K, not every sample since


@pytest.mark.parametrize("error", ["time", "path"])
def test_the_lookahead_holds_the_vehicle_to_the_clock_or_only_to_the_path(
        error: Literal["time", "path"]) -> None:
    """A vehicle forecast to land 0.3 m behind its setpoint along the line and 0.1 m east of
    it: measured against the clock (`time`) the look-ahead pushes the reference ahead and
    west; against the path (`path`, the forecast's closest points) lagging along the line is no
    deviation, so only the sideways error is corrected."""
    method = Method(law="lookahead", gains=Gains(kp=1.0, ki=0.0, kd=0.0), velocity="feedforward",
                    lookahead=Lookahead(horizon=8, step_gain=0.4, error=error))
    tr = Tracker(LINE, method, cfg(), predictor=Offset(np.array([-0.3, 0.1, 0.0])))
    for k in range(120):
        tr.observe(2.0 + k * DT, [2.0 + k * DT, 0.0, -1.0], [1.0, 0.0, 0.0])  # on the path: d = 0
        cmd = tr.command()
    assert cmd.c[1] == pytest.approx(-0.1, abs=1e-3)  # the forecast driven onto the line
    if error == "time":
        assert cmd.c[0] == pytest.approx(0.3, abs=1e-3)  # and onto the clock
    else:
        assert abs(cmd.c[0]) < 1e-6  # along the line: left where it was


def test_the_measured_bias_from_the_path_lies_across_it() -> None:
    """`error: path` with `bias: measured`: the forecast error from the path lies across the
    path, so the bias taken from it must too. The shipped model forecasts a vehicle that flies
    its velocity setpoint exactly (on the line, along north) wrongly, along the path as well as
    across it; a bias with its along-track part pushed the correction along the path step after
    step (c_north 0.47 m after 8 s, before the fix). Across the line it still corrects."""
    base = load_tracker_config().method("best")
    assert base.lookahead is not None
    la = base.lookahead.model_copy(update={"error": "path", "bias": "measured",
                                           "bias_window_steps": 5})
    method = base.model_copy(update={"lookahead": la, "latency": "ignore",
                                     "velocity_filter_s": None})
    tr = Tracker(LINE, method, load_tracker_config(),
                 model=load_model(params_dir() / "models" / "broad-state-pd"))
    p, v = np.array([0.0, -0.05, -1.0]), np.array([1.0, 0.0, 0.0])
    cs = []
    for k in range(160):
        tr.observe(k * DT, p, v)
        cmd = tr.command()
        cs.append(cmd.c)
        v = cmd.r_v.copy()
        p = p + DT * v
    c = np.array(cs)
    assert np.abs(tr._bias[0]) > 0.005  # the model's forecasts do miss along the path
    assert np.abs(c[:, 0]).max() < 1e-9  # and the correction never moves along it
    assert np.abs(c[40:, 1]).max() > 0.01  # across it, the look-ahead corrects


@pytest.mark.parametrize("guard", ["none", "rule"])
def test_the_product_guard_flies_the_rule_where_the_model_forecasts_worse(
        guard: Literal["none", "rule"]) -> None:
    """A vehicle that flies its velocity setpoint exactly, starting 5 cm west of the line: it
    follows every shift of its setpoint at once, exactly what the non-learned rule assumes, and
    not the quadrotor the shipped model forecasts (its forecasts missed by about 11 cm). With
    `guard: rule`, once a window of replays has shown the model's misses to be the larger, the
    rule flies: every later command is marked and its correction is the rule's own (a PID on
    the observed deviation). Without the guard the look-ahead keeps flying."""
    base = load_tracker_config().method("best")
    assert base.lookahead is not None
    la = base.lookahead.model_copy(update={"guard": guard, "guard_window_steps": 20})
    method = base.model_copy(update={"lookahead": la, "latency": "ignore",
                                     "velocity_filter_s": None})
    # the shipped limits but the correction's rate: the rule's kd on a vehicle without lag
    # swings c by more than it allows, so its output would not be the rule's own
    limits = load_tracker_config().limits
    tr = Tracker(LINE, method, cfg(correction_max_m=limits.correction_max_m,
                                   integral_max_m=limits.integral_max_m,
                                   speed_max_m_s=limits.speed_max_m_s,
                                   prediction_jump_max_m=limits.prediction_jump_max_m),
                 model=load_model(params_dir() / "models" / "broad-state-pd"))
    p, v = np.array([0.0, -0.05, -1.0]), np.array([1.0, 0.0, 0.0])
    ruled, fell_back, rule_c, cs = [], [], [], []
    d_prev, integral = np.zeros(3), np.zeros(3)
    for k in range(160):
        tr.observe(k * DT, p, v)
        cmd = tr.command()
        integral = clamp_norm(integral + cmd.d, limits.integral_max_m / method.gains.ki)
        ruled.append(cmd.ruled)
        fell_back.append(cmd.fallback)
        rule_c.append(pid(cmd.d, d_prev, integral, method.gains))
        cs.append(cmd.c)
        d_prev = cmd.d
        v = cmd.r_v.copy()
        p = p + DT * v
    if guard == "none":
        assert not any(ruled)
        assert tr.rule_steps == 0
        assert not np.allclose(cs[-1], rule_c[-1], atol=1e-3)
        return
    # K samples (20 steps), then a full window of replays, before any verdict; from then on
    # the rule flies every step, by the product guard's verdict or, where the model's forecast
    # of the rule's swinging setpoints is absurd, by the NaN and absurdity guard's
    assert not any(ruled[:39]), "".join(str(int(x)) for x in ruled)
    assert ruled[40]
    assert all(r or f for r, f in zip(ruled[40:], fell_back[40:], strict=True))
    assert sum(ruled) > 80
    assert tr.rule_steps == sum(ruled)
    for k in range(40, 160):
        assert np.allclose(cs[k], rule_c[k], atol=1e-9), k
