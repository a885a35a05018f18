"""A live flight scored on the truth two ways: from the truth at rest (the user's take-off
point) and from the home the companion estimated (the evaluator's frame)."""

from __future__ import annotations

import numpy as np
import pytest

from companion.evaluation.ulog_truth import UlogTrack, score_on_truth
from companion.trajectory import through


def test_the_home_estimates_error_is_in_the_users_score_not_the_evaluators() -> None:
    """An estimate off by a constant 2 cm sideways: home (estimated at rest) is off by it too, and
    the companion flies its estimate onto home + path, so the truth lies exactly on the path from
    the take-off point (0 cm), and 2 cm off it from the estimated home: what the evaluator, whose
    missions start at the local origin with no home estimate, scores for the same estimate."""
    line = through([[0, 0, -1], [5, 0, -1]], durations=[5.0], start_velocity=[1, 0, 0],
                   end_velocity=[1, 0, 0])
    error = np.array([0.0, 0.02, 0.0])
    t = np.arange(0.0, 15.0, 0.01)  # autopilot s: 5 s at rest, the mission, a hover
    mission_t = np.clip(t - 5.0, 0.0, line.duration)
    truth = np.where((t < 5.0)[:, None], 0.0, line.position(mission_t))  # at rest at 0, then up
    track = UlogTrack(t_est=t, est=truth + error, t_truth=t, truth=truth)
    home = error  # the estimate at rest
    clock = 5.0 + np.arange(0.0, line.duration, 0.05)
    p = np.array([np.interp(clock, t, (truth + error)[:, i]) for i in range(3)]).T - home
    score = score_on_truth(track, line, clock, p, home)
    assert score.align_rms_cm < 0.01
    assert score.avg_dev_cm < 0.01
    assert score.avg_dev_from_home_cm == pytest.approx(2.0, abs=0.01)
