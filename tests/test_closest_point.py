"""The paper's closest-point query: the windowed, refined search against a brute-force argmin."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.trajectory import Trajectory, concatenate, hold, through

FINE = 200_001  # brute-force samples over the whole trajectory


def brute(tr: Trajectory, q: np.ndarray) -> np.ndarray:
    t = np.linspace(0.0, tr.duration, FINE)
    p = tr.position(t)
    out: np.ndarray = np.sqrt(((p[None] - q[:, None]) ** 2).sum(-1)).min(axis=1)
    return out


waypoints = st.lists(st.tuples(st.floats(-3, 3), st.floats(-3, 3), st.floats(-2, -0.5)),
                     min_size=2, max_size=5)


@settings(max_examples=25, deadline=None)
@given(pts=waypoints, speed=st.floats(0.3, 2.0), seed=st.integers(0, 1000))
def test_global_search_agrees_with_the_full_argmin(pts: list[tuple[float, float, float]],
                                                  speed: float, seed: int) -> None:
    a = np.array(pts)
    if (np.linalg.norm(np.diff(a, axis=0), axis=1) < 0.2).any():
        return  # repeated waypoints are refused by through()
    tr = through(a, speeds=speed)
    rng = np.random.default_rng(seed)
    q = tr.position(rng.uniform(0, tr.duration, 20)) + rng.normal(0, 0.3, (20, 3))
    _, p, _ = tr.closest(q)
    # the refined answer is never worse than the brute force, and at most its grid error above
    got = np.linalg.norm(p - q, axis=1)
    assert (got <= brute(tr, q) + 1e-6).all()


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), offset=st.floats(0.0, 0.3))
def test_windowed_scalar_search_equals_the_global_one_on_a_slalom(seed: int, offset: float) -> None:
    tr = through(np.array([[0, 0, -1], [2, 0.5, -1], [4, -0.5, -1], [6, 0.5, -1], [8, 0, -1]]),
                 durations=[2.5] * 4)
    rng = np.random.default_rng(seed)
    t0 = rng.uniform(0, tr.duration)
    q = tr.position(t0) + offset * rng.normal(size=3) / np.sqrt(3)
    t_g, p_g, _ = tr.closest(q[None])
    hint = tr.arc_length(t0) + rng.uniform(-0.3, 0.3)  # m: where the vehicle was a step ago
    t_w, p_w, _ = tr.closest(q, s_hint=hint, window_m=1.0)
    assert np.linalg.norm(p_w - q) <= np.linalg.norm(p_g[0] - q) + 1e-6
    assert abs(float(t_w) - float(t_g[0])) < 1e-3


def test_on_a_path_that_loops_back_the_window_keeps_the_current_pass() -> None:
    # out along north and back 5 cm to the side: the return pass lies 5 cm from the outbound one
    tr = concatenate([through([[0, 0, -1], [4, 0, -1]], speeds=1.0),
                      through(np.array([[4, 0, -1], [4, 0.05, -1]]), speeds=0.1),
                      through([[4, 0.05, -1], [0, 0.05, -1]], speeds=1.0)])
    q = np.array([1.0, 0.04, -1.0])  # nearer the return pass (1 cm) than the outbound (4 cm)
    t_all, _, _ = tr.closest(q[None])
    assert t_all[0] > tr.knots[2]  # the paper's global argmin jumps to the return pass
    t_out, p_out, _ = tr.closest(q, s_hint=1.0, window_m=1.0)  # flying outbound, ~1 m in
    assert float(t_out) < tr.knots[1]
    assert abs(p_out[1]) < 1e-9  # the outbound pass, y = 0


def test_scalar_and_vector_paths_agree() -> None:
    tr = through([[0, 0, -1], [3, 1, -2], [5, -1, -1]], speeds=[0.8, 1.2])
    rng = np.random.default_rng(1)
    ts = rng.uniform(-0.5, tr.duration + 0.5, 50)
    for t in ts:
        for a, b in zip(tr.sample(float(t)), tr.sample(np.array([t])), strict=True):
            assert np.allclose(a, b[0], atol=1e-12)
    q = tr.position(np.clip(ts, 0, tr.duration)) + rng.normal(0, 0.1, (50, 3))
    s = np.array([tr.arc_length(float(t)) for t in ts])
    tv, pv, _ = tr.closest(q, s_hint=s, window_m=1.0)
    for i in range(50):
        t1, p1, _ = tr.closest(q[i], s_hint=float(s[i]), window_m=1.0)
        # one Newton step here, two there: equal to well below a micrometre
        assert abs(float(t1) - tv[i]) < 1e-5
        assert np.allclose(p1, pv[i], atol=1e-7)


def test_the_window_is_arc_length_so_a_hold_longer_than_it_is_passed_at_once() -> None:
    """A 3 s hold at the corner: 0.5 m along the next leg, searched about the hold's progress,
    the closest point is on that leg (a 1 s window in time saw only the hold; issue 14)."""
    tr = concatenate([through([[0, 0, -1], [3, 0, -1]], speeds=1.0), hold([3, 0, -1], 3.0),
                      through([[3, 0, -1], [3, 3, -1]], speeds=1.0)])
    assert tr.length == pytest.approx(6.0, abs=1e-3)
    q = np.array([3.05, 0.5, -1.0])
    t, p, s = tr.closest(q, s_hint=tr.arc_length(4.0), window_m=1.0)  # progress: in the hold
    assert float(t) > tr.knots[2]
    assert np.allclose(p, [3.0, 0.5, -1.0], atol=1e-6)
    assert float(s) == pytest.approx(3.5, abs=1e-3)


def test_the_span_reaches_the_clock_on_a_corner_cut() -> None:
    """Inside a sharp corner (a 150-degree turn), nearer the next leg than the last: searched
    about the last progress alone the search stays on the last leg; with the clock's progress
    on the next leg the span covers both, and the nearer wins."""
    c = np.array([4.0, 0.0, -1.0])
    back = c + 4.0 * np.array([np.cos(np.radians(150)), np.sin(np.radians(150)), 0.0])
    tr = concatenate([through(np.array([[0.0, 0.0, -1.0], c]), speeds=1.0), hold(c, 0.5),
                      through([c, back], speeds=1.0)])
    # 1.6 m from the corner, 10 degrees off the next leg: 0.28 m from it, 0.55 m from the last
    q = c + 1.6 * np.array([np.cos(np.radians(160)), np.sin(np.radians(160)), 0.0])
    _, p_g, s_g = tr.closest(q[None])
    assert float(s_g[0]) > 4.0 + 1.0  # the global closest point: on the next leg, 1 m past it
    _, _, s_old = tr.closest(q, s_hint=3.0, window_m=1.0)
    assert float(s_old) <= 4.0  # the window about the last progress misses it
    _, p, _ = tr.closest(q, s_hint=3.0, window_m=1.0, s_clock=5.0)
    assert np.allclose(p, p_g[0], atol=1e-9)
