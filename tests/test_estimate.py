"""The estimator-output model: its measured statistics against the profile, and its contracts."""

from __future__ import annotations

import math
import statistics
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from mtcommon.yamlio import ParamsError
from sitl.batch import Setpoints, fly, make_engine
from sitl.engine.estimator import inverse_normal, normal
from sitl.estimate import (
    GROUPS,
    IDEAL,
    ErrorGroup,
    EstimateProfile,
    load_estimate,
    parse_estimate,
    shipped_estimates,
)
from sitl.faults import EstimateBias, ImuRotation, ThrustLoss

HOVER = Setpoints(position=[0.0, 0.0, -1.0], velocity=[0.0, 0.0, 0.0])


def _profile(group: str, gm_sigma: float, gm_tau_s: float, white: float) -> EstimateProfile:
    groups = {g: ErrorGroup(0.0, 1.0, 0.0) for g in GROUPS}
    groups[group] = ErrorGroup(gm_sigma, gm_tau_s, white)
    return EstimateProfile("test", groups)


def _errors(profile: EstimateProfile, n: int, seconds: float, every: int = 5) -> np.ndarray:
    """(samples, n, 3) estimate minus truth of position, sampled every `every` physics steps."""
    engine = make_engine([[]] * n, fc="pd", start=(0.0, 0.0, -1.0))
    engine.set_estimate(profile, seed=np.arange(n))
    out = []
    for _ in range(round(seconds * engine.physics_rate_hz / every)):
        engine.set_setpoint(position=HOVER.position, velocity=HOVER.velocity)
        engine.advance(every)
        out.append(engine.sensed_position - engine.position)
    return np.array(out)


def test_gauss_markov_sigma_and_correlation_time_match_the_profile() -> None:
    sigma, tau = 0.01, 0.5
    e = _errors(_profile("position_xy", sigma, tau, 0.0), n=60, seconds=40.0)
    x = e[:, :, :2].reshape(len(e), -1)  # both horizontal axes of every vehicle
    measured = float(x.std())
    assert measured == pytest.approx(sigma, rel=0.10)
    # the autocorrelation falls to 1/e at the correlation time
    lag = round(tau / 0.01)  # samples are 10 ms apart (5 physics steps at 500 Hz)
    rho = float(np.mean(x[lag:] * x[:-lag]) / np.mean(x * x))
    tau_measured = -tau / math.log(rho)
    assert tau_measured == pytest.approx(tau, rel=0.10)
    assert np.abs(e[:, :, 2]).max() == 0.0  # the vertical group was left at zero


def test_white_part_sigma_and_whiteness() -> None:
    e = _errors(_profile("position_z", 0.0, 1.0, 0.004), n=40, seconds=10.0)
    z = e[:, :, 2]
    assert float(z.std()) == pytest.approx(0.004, rel=0.10)
    rho = float(np.mean(z[1:] * z[:-1]) / np.mean(z * z))  # one estimator period apart
    assert abs(rho) < 0.05


def test_the_noise_stream_is_standard_normal_and_no_draw_repeats_another() -> None:
    """Every draw of every update has its own counter: 18 per update (before, nine Box-Muller
    pairs at a stride of 16 made the last pair of one update the first of the next, so the yaw
    drive of one update was the x drive of the next). The quantile function is Acklam's, to
    1e-8 of the exact one, in the tails too."""
    exact = statistics.NormalDist()
    for p in (1e-12, 1e-6, 0.001, 0.02, 0.024, 0.025, 0.3, 0.5, 0.77, 0.976, 0.999, 1 - 1e-9):
        assert inverse_normal(p) == pytest.approx(exact.inv_cdf(p), rel=1e-8, abs=1e-9), p
    updates = 20_000
    z = np.array([[normal(123.0, float(c), j) for j in range(18)] for c in range(1, updates + 1)])
    assert abs(z.mean()) < 0.01
    assert z.std() == pytest.approx(1.0, abs=0.01)
    corr = np.corrcoef(z.T)  # every pair of draws within an update: independent
    assert np.abs(corr - np.eye(18)).max() < 0.04
    last_first = np.corrcoef(z[:-1, 17], z[1:, 0])[0, 1]  # across consecutive updates
    assert abs(last_first) < 0.04
    assert not np.isin(z[1:, :2], z[:-1, 16:]).any()


def test_output_delay_is_measured_from_the_published_estimate() -> None:
    profile = replace(load_estimate("mocap"), delay_s=0.05)
    engine = make_engine([[]] * 3, fc="pd", start=(0.0, 0.0, -1.0))
    engine.set_estimate(profile, seed=[1, 2, 3])
    h = fly(engine, reference=lambda t: Setpoints(position=[0.5 * t, 0.0, -1.0],
                                                  velocity=[0.5, 0.0, 0.0]), duration_s=4.0)
    assert h.t[-1] - engine.estimate_time[0] == pytest.approx(0.05, rel=0.10)
    # moving at 0.5 m/s north, the published estimate trails the sensed one by 2.5 cm
    lagging = engine.sensed_position[:, 0] - engine.estimate_position[:, 0]
    assert lagging == pytest.approx(np.full(3, 0.025), abs=0.0025)


def test_noise_of_a_vehicle_does_not_depend_on_its_batch() -> None:
    """Counter-based streams: paired comparisons see the same errors wherever a run flies."""
    vision = load_estimate("vision")
    alone = make_engine([[]], fc="pd", start=(0.0, 0.0, -1.0))
    alone.set_estimate(vision, seed=7)
    crowd = make_engine([[]] * 5, fc="pd", start=(0.0, 0.0, -1.0))
    crowd.set_estimate(vision, seed=[1, 2, 7, 3, 4])
    for e in (alone, crowd):
        for _ in range(20):
            e.set_setpoint(position=HOVER.position)
            e.advance(25)
    assert np.array_equal(alone.sensed_position[0], crowd.sensed_position[2])
    assert not np.array_equal(crowd.sensed_position[1], crowd.sensed_position[2])


def test_setting_one_vehicle_leaves_the_others_streams_alone() -> None:
    """The evaluator sets each row's estimate in turn, the same seed for every variant of a
    start; setting a row must not step the noise of rows set before it (it did: row i of n
    took n - i steps, and identical gains scored 2.01-2.29 cm on one tuning set), nor must a
    later row's longer delay, which resizes every row's ring."""
    vision = load_estimate("vision")
    alone = make_engine([[]], fc="pd", start=(0.0, 0.0, -1.0))
    alone.set_estimate(vision, seed=7)
    rows = make_engine([[]] * 4, fc="pd", start=(0.0, 0.0, -1.0))
    for row in range(3):
        rows.set_estimate(vision, rows=[row], seed=7)
    rows.set_estimate(replace(vision, delay_s=0.05), rows=[3], seed=7)
    for e in (alone, rows):
        for _ in range(20):
            e.set_setpoint(position=HOVER.position)
            e.advance(25)
    for row in range(4):
        assert np.array_equal(alone.sensed_position[0], rows.sensed_position[row])
    assert np.array_equal(alone.estimate_position[0], rows.estimate_position[0])


def test_ideal_is_bit_for_bit_the_truth() -> None:
    faults = [[ThrustLoss.paper(2, 0.7)]]
    plain = make_engine(faults, fc="px4")
    ideal = make_engine(faults, fc="px4")
    ideal.set_estimate(IDEAL)
    other = make_engine(faults + [[]], fc="px4")  # a noisy neighbour turns the estimator on
    other.set_estimate(load_estimate("vision"), rows=[1], seed=3)
    ref = lambda t: Setpoints(position=[0.5 * t, 0.2 * math.sin(t), -1.0])  # noqa: E731
    a, b, c = (fly(e, reference=ref, duration_s=3.0) for e in (plain, ideal, other))
    assert np.array_equal(a.position, b.position)
    assert np.allclose(a.position[:, 0], c.position[:, 0], rtol=0, atol=1e-12)


def test_imu_rotation_drifts_as_px4_sih_does() -> None:
    """SENS_BOARD_X_OFF = -8 deg drifts PX4 SIH east (../shared/px4-sih README); so here."""
    engine = make_engine([[ImuRotation(roll_deg=-8.0)]], fc="pd", start=(0.0, 0.0, -1.0))
    fly(engine, reference=lambda t: HOVER, duration_s=3.0)
    assert engine.position[0, 1] > 0.05  # east: the PD loop holds a steady offset
    assert engine.sensed_position[0, 1] == pytest.approx(engine.position[0, 1])


def test_estimate_bias_moves_the_vehicle_not_the_estimate() -> None:
    engine = make_engine([[EstimateBias(north_m=0.3)]], fc="px4", start=(0.0, 0.0, -1.0))
    fly(engine, reference=lambda t: HOVER, duration_s=6.0)
    assert engine.sensed_position[0, 0] == pytest.approx(0.0, abs=0.02)  # on the setpoint
    assert engine.position[0, 0] == pytest.approx(-0.3, abs=0.02)  # really 0.3 m south


def test_profiles_ship_with_sources_and_bad_ones_name_the_key(tmp_path: Path) -> None:
    # SIM_EST_PROF's indices stay as they shipped; a profile added later takes the next one
    assert shipped_estimates() == ["ideal", "gnss", "mocap", "vision", "px4-sih"]
    assert parse_estimate("vision@50ms").delay_s == pytest.approx(0.05)
    assert load_estimate("ideal").ideal
    text = (load_estimate.__globals__["params_dir"]() / "estimates" / "vision.yaml").read_text()
    bad = tmp_path / "bad.yaml"
    bad.write_text(text.replace("{value: 0.01,   unit: m,", "{value: -0.01,   unit: m,", 1))
    with pytest.raises(ParamsError, match=r"bad.yaml:\d+: position_xy_gm_sigma"):
        load_estimate(bad)
    with pytest.raises(ParamsError, match="delay"):
        parse_estimate("vision@2s")
    with pytest.raises(ParamsError, match="no estimate"):
        load_estimate("nonesuch")
