"""A live flight scored on the truth two ways: from the truth at rest (the user's take-off
point) and from the home the companion estimated (the evaluator's frame)."""

from __future__ import annotations

import numpy as np
import pytest

from companion.evaluation.px4compare import Flight, table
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
    track = UlogTrack(t_est=t, est=truth + error, t_truth=t, truth=truth, shared_frame=True)
    home = error  # the estimate at rest
    clock = 5.0 + np.arange(0.0, line.duration, 0.05)
    p = np.array([np.interp(clock, t, (truth + error)[:, i]) for i in range(3)]).T - home
    score = score_on_truth(track, line, clock, p, home)
    assert score.align_rms_cm < 0.01
    assert score.avg_dev_cm < 0.01
    assert score.avg_dev_from_home_cm == pytest.approx(2.0, abs=0.01)


def test_from_the_estimated_home_is_not_claimed_across_two_frames() -> None:
    """PX4 SIH: EKF2's local origin is where it had its first fix, 41 cm from SIH's here (the
    home PX4 SIH reported in one flight, 0.04, -0.18, -0.365 m). The truth from the estimated
    home would be that offset, not a deviation; it is left out ("-"), the truth from rest kept."""
    line = through([[0, 0, -1], [5, 0, -1]], durations=[5.0], start_velocity=[1, 0, 0],
                   end_velocity=[1, 0, 0])
    origin = np.array([0.04, -0.18, -0.365])  # SIH's frame seen from EKF2's
    t = np.arange(0.0, 15.0, 0.01)
    truth = np.where((t < 5.0)[:, None], 0.0, line.position(np.clip(t - 5.0, 0.0, line.duration)))
    track = UlogTrack(t_est=t, est=truth + origin, t_truth=t, truth=truth)  # as load_ulog
    clock = 5.0 + np.arange(0.0, line.duration, 0.05)
    p = np.array([np.interp(clock, t, truth[:, i]) for i in range(3)]).T
    score = score_on_truth(track, line, clock, p, origin)
    assert score.avg_dev_cm < 0.01
    assert np.isnan(score.avg_dev_from_home_cm)
    flight = Flight("px4-rtk", "no fault", "best", score, 0.0, 0.0, 0, -0.365)
    header, _, row = table([flight], ["px4-rtk"]).splitlines()
    cells = dict(zip(header.split("|"), row.split("|"), strict=True))
    assert cells[" px4-rtk truth from est. home avg "].strip() == "-"


def test_an_estimate_that_moves_in_flight_is_the_floor_the_table_shows() -> None:
    """EKF2's error on PX4 SIH changes between rest and flight (docs/px4.md: 10 cm 3-D on the
    slalom): right at rest, 3 cm sideways in flight. The companion flies its estimate exactly
    onto the path, so the truth is 3 cm off it, and the estimate's own error, which the table
    shows beside the truth, is the same 3 cm: the floor no companion on that estimate goes under."""
    line = through([[0, 0, -1], [5, 0, -1]], durations=[5.0], start_velocity=[1, 0, 0],
                   end_velocity=[1, 0, 0])
    t = np.arange(0.0, 15.0, 0.01)
    flying = t >= 5.0
    error = np.where(flying[:, None], [0.0, 0.03, 0.0], 0.0)
    est = np.where(flying[:, None], line.position(np.clip(t - 5.0, 0.0, line.duration)), 0.0)
    track = UlogTrack(t_est=t, est=est, t_truth=t, truth=est - error)
    clock = 5.0 + np.arange(0.0, line.duration, 0.05)
    p = np.array([np.interp(clock, t, est[:, i]) for i in range(3)]).T
    score = score_on_truth(track, line, clock, p, np.zeros(3))
    assert score.avg_dev_cm == pytest.approx(3.0, abs=0.05)
    assert score.est_error_p50_cm == pytest.approx(3.0, abs=0.05)
    flight = Flight("px4-rtk", "no fault", "best", score, 0.0, 0.0, 0, 0.0)
    header, _, row = table([flight], ["px4-rtk"]).splitlines()
    cells = dict(zip(header.split("|"), row.split("|"), strict=True))
    assert cells[" px4-rtk est error p50 "].strip() == "3.0"
    assert cells[" px4-rtk truth avg / max "].strip().startswith("3.0 /")
