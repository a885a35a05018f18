"""The Tracker's progress along the path: its d against the global closest point, on generated
missions (holds, corners, slow segments, paths that loop back) flown in the SITL batch mode."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.config import load_tracker_config, load_tuned_gains
from companion.evaluation.runs import Flight, RowSpec, fly_rows
from companion.evaluation.variants import Models, load_variants, variant_method
from companion.mission import Mission, load_mission
from companion.tracker import Tracker
from companion.trajectory import Trajectory
from mtcommon.data import missions_dir
from sitl.faults import fault_from_mapping

Array = np.ndarray
BRUTE_STEP_S = 0.001  # the brute-force samples of the path that judge ambiguity and distance
# A point is unambiguous when every part of the path more than BRANCH_M of arc away from its
# global closest point is farther from it than max(SELF_M, (1 + MARGIN_SHARE) d + MARGIN_M),
# d its distance to that closest point: no other branch of the path (another pass, the far side
# of a corner) competes for it. SELF_M: where the path comes back within half a metre of itself
# (a mission ending beside its start, a leg back beside an earlier one) a vehicle that strays
# towards the other pass is nearer it than its own, and geometry alone cannot tell which it
# flies; the Tracker keeps its own pass there by design, the global argmin jumps. 0.75 m, not
# 0.5: under F1* on px4 the rule passed a corner at cruise speed 0.6 m off its own leg, 0.25 m
# from a leg that comes back 4 s later 0.7 m beside it (the vehicle is on its own pass, the
# nearest point on the other). MARGIN_SHARE: 0.65 m from one pass and 0.72 m from the other (a
# U-turn flown wide) is either.
BRANCH_M = 1.0
SELF_M = 0.75
MARGIN_M = 0.05
MARGIN_SHARE = 0.25
AGREE_M = 0.001  # the Tracker's d and the global closest point's, where unambiguous
F1STAR = {"kind": "thrust_loss", "paper_propeller": 2, "efficiency": 0.7}


def generated_mission(rng: np.random.Generator, name: str) -> Mission:
    """3-6 waypoints at random turns (sharp corners included) and speeds (0.3-2 m/s), a hold
    after each with probability 0.4 (0.3-3 s), and with probability 0.3 a leg back to 0.15-0.6 m
    beside an earlier waypoint: a path that loops back near its own earlier pass."""
    start = np.array([0.0, 0.0, -2.0])
    pts = [start]
    segments: list[dict[str, object]] = []
    heading = rng.uniform(0, 2 * np.pi)
    for _ in range(int(rng.integers(3, 7))):
        if len(pts) > 2 and rng.random() < 0.3:
            back = pts[int(rng.integers(0, len(pts) - 2))]
            side = rng.uniform(0.15, 0.6) * np.array([*_unit(rng.uniform(0, 2 * np.pi)), 0.0])
            to = back + side
        else:
            heading += rng.uniform(-2.6, 2.6)  # up to 150 degrees: corners as sharp as a U-turn
            to = pts[-1] + rng.uniform(1.5, 4.0) * np.array([*_unit(heading), 0.0])
            to[2] = rng.uniform(-3.0, -1.5)
        segments.append({"to": [float(x) for x in to], "speed_m_s": float(rng.uniform(0.3, 2.0))})
        pts.append(to)
        if rng.random() < 0.4:
            segments.append({"hold_s": float(rng.uniform(0.3, 3.0))})
    return Mission.model_validate({"name": name, "start": [float(x) for x in start],
                                   "segments": segments, "takeoff_altitude_m": 2.0})


def _unit(angle: float) -> Array:
    return np.array([np.cos(angle), np.sin(angle)])


@dataclass(frozen=True)
class Judged:
    """Each query's global nearest distance (m) and whether it is unambiguous."""

    distance: Array
    unambiguous: Array


def judge(traj: Trajectory, q: Array) -> Judged:
    """Brute force over the path sampled every millisecond, independent of the Tracker's
    search: the nearest sample, and the nearest sample more than BRANCH_M of arc from it."""
    ts = np.arange(0.0, traj.duration + BRUTE_STEP_S, BRUTE_STEP_S)
    ps = traj.position(np.minimum(ts, traj.duration))
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(ps, axis=0), axis=1))])
    dist, clear = np.empty(len(q)), np.empty(len(q), dtype=bool)
    for i, x in enumerate(q):
        dd = np.linalg.norm(ps - x, axis=1)
        j = int(dd.argmin())
        far = np.abs(arc - arc[j]) > BRANCH_M
        dist[i] = dd[j]
        rival = max(SELF_M, (1 + MARGIN_SHARE) * dd[j] + MARGIN_M)
        clear[i] = not far.any() or bool(dd[far].min() > rival)
    return Judged(dist, clear)


def disagreement(traj: Trajectory, q: Array, d: Array) -> tuple[Array, Judged]:
    """|d - (global closest - q)| (m) per query, and the brute-force judgement."""
    _, nearest, _ = traj.closest(q)
    return np.linalg.norm(d - (nearest - q), axis=1), judge(traj, q)


def test_judge_sees_the_other_pass_of_a_path_that_loops_back() -> None:
    """The definition of ambiguous, on a hand-made case: out along north and back 0.8 m to the
    side (holds between, so each leg is straight); near the outbound pass and outside it the
    point is clear, within 0.75 m of both passes it is not."""
    m = Mission.model_validate({"name": "back", "start": [0, 0, -2], "segments": [
        {"to": [4, 0, -2], "speed_m_s": 1.0}, {"hold_s": 1.0}, {"to": [4, 1.2, -2], "speed_m_s": 0.3},
        {"hold_s": 1.0}, {"to": [0, 1.2, -2], "speed_m_s": 1.0}]})
    q = np.array([[2.0, y, -2.0] for y in (0.0, -0.2, 0.25, 0.5, 0.6)])
    j = judge(m.trajectory(), q)
    # 0.25 m from the outbound, 0.95 from the return: clear; 0.5 / 0.7 and 0.6 / 0.6: not
    assert j.unambiguous.tolist() == [True, True, True, False, False]
    assert j.distance == pytest.approx([0.0, 0.2, 0.25, 0.5, 0.6], abs=1e-6)


def _fly(missions: list[Mission], fc: str, seed: int) -> list[tuple[Trajectory, Array, Array]]:
    """Each mission flown uncorrected and under the non-learned rule, with and without F1*, in
    one batched engine: (trajectory, the positions the Tracker saw, its d) per row."""
    cfg = load_tracker_config()
    variants, tuned = load_variants(), load_tuned_gains()
    specs = []
    for i, m in enumerate(missions):
        faults = (fault_from_mapping(F1STAR, "test"),) if i % 2 else ()
        flight = Flight(m.name, m.trajectory(), faults, "thrust")
        for name in ("baseline", "no_predictor"):
            v = variants[name]
            specs.append(RowSpec(flight, v, variant_method(v, cfg, fc, tuned=tuned),
                                 m.start_ned.copy(), seed + i, i))
    runs = fly_rows(specs, fc, cfg=cfg, models=Models())
    out = []
    for s, r in zip(specs, runs, strict=True):
        assert r.p_est is not None
        assert r.d is not None
        out.append((s.flight.trajectory, r.p_est, r.d))
    return out


@pytest.mark.parametrize("fc", ["pd", "px4"])
def test_the_trackers_d_is_the_global_closest_point_where_unambiguous(fc: str) -> None:
    """Eight generated missions (seeded) flown in the SITL: at every unambiguous step the
    Tracker's d is the global closest point's within 1 mm; at least half the steps are
    unambiguous (the judgement is not what makes this pass: 6,717 of 10,480 on PD)."""
    rng = np.random.default_rng(14)
    missions = [generated_mission(rng, f"gen{i}") for i in range(8)]
    assert any(any("hold_s" in s.model_dump() for s in m.segments) for m in missions)
    worst, steps, clear = 0.0, 0, 0
    for traj, q, d in _fly(missions, fc, seed=0):
        miss, j = disagreement(traj, q, d)
        assert (miss[j.unambiguous] <= AGREE_M).all(), (
            f"{fc}: d off the global closest point by {miss[j.unambiguous].max():.4f} m")
        # and never farther than the brute force's nearest sample, which knows nothing of the
        # Tracker's search (it can be nearer: the samples are 1 ms, up to 2 mm, apart; it is
        # farther by a few um where the path leaves a rest, and Newton converges slowly)
        excess = np.linalg.norm(d, axis=1) - j.distance
        assert (excess[j.unambiguous] <= AGREE_M).all()
        worst = max(worst, float(miss[j.unambiguous].max()))
        steps += len(q)
        clear += int(j.unambiguous.sum())
    assert clear >= 0.5 * steps  # the loop-backs (0.15-0.6 m beside) make the rest ambiguous
    print(f"{fc}: {clear} of {steps} steps unambiguous, worst |d - global| {1e3 * worst:.4f} mm")


def test_on_the_shipped_square_d_is_the_global_closest_point() -> None:
    """missions/square.yaml (0.5 s holds at the corners) under the rule, with and without F1*,
    on both FC profiles: the issue's case (the rule saturated at 1 m there)."""
    square = load_mission(missions_dir() / "square.yaml")
    for fc in ("pd", "px4"):
        for traj, q, d in _fly([square, square], fc, seed=3):
            miss, j = disagreement(traj, q, d)
            # the start and the end share a corner, each corner joins two legs: within 0.75 m
            # of both is ambiguous (measured 64-72 % of the steps clear)
            assert j.unambiguous.mean() > 0.5
            assert (miss[j.unambiguous] <= AGREE_M).all()


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31), lag=st.floats(0.0, 0.6), side_m=st.floats(0.0, 0.4),
       dwell_s=st.floats(0.0, 3.0))
def test_a_lagging_dwelling_vehicle_keeps_its_progress(seed: int, lag: float, side_m: float,
                                                       dwell_s: float) -> None:
    """Kinematic, without a simulator: a vehicle that lags the clock by a growing share, stops
    for a while somewhere, and flies off to one side; the Tracker's d is the global closest
    point's within 1 mm wherever that is unambiguous."""
    rng = np.random.default_rng(seed)
    traj = generated_mission(rng, "kin").trajectory()
    cfg = load_tracker_config()
    tracker = Tracker(traj, cfg.method("no_predictor"), cfg)
    n = int((traj.duration * (1 + lag) + dwell_s + 1.0) / cfg.dt)
    t = np.arange(n) * cfg.dt
    stop = rng.uniform(0, traj.duration)
    t_path = np.where(t < stop, t, np.maximum(stop, t - dwell_s)) / (1 + lag)  # where it flies
    p = traj.position(t_path)
    wobble = np.stack([np.sin(t), np.cos(0.7 * t), 0.2 * np.sin(1.3 * t)], axis=1)
    q = p + side_m * wobble
    d = np.array([_observed_d(tracker, float(tk), qk) for tk, qk in zip(t, q, strict=True)])
    miss, j = disagreement(traj, q, d)
    assert (miss[j.unambiguous] <= AGREE_M).all()


def _observed_d(tracker: Tracker, t: float, q: Array) -> Array:
    tracker.observe(t, q, np.zeros(3))
    return tracker.command().d
