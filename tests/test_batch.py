"""Batch mode: one engine for N vehicles gives each vehicle exactly its single-vehicle flight."""

from __future__ import annotations

import numpy as np
import pytest

from sitl.batch import Setpoints, fly, make_engine
from sitl.engine import Engine
from sitl.faults import AttitudeBias, Fault, ThrustLoss, Wind


def _line(t: float) -> Setpoints:
    """A 0.5 m/s line north at 1 m altitude."""
    return Setpoints(position=[0.5 * t, 0.0, -1.0], velocity=[0.5, 0.0, 0.0])


FAULTS: list[list[Fault]] = [[], [ThrustLoss(rotor=3, efficiency=0.7)], [AttitudeBias(roll_rad=-0.14)],
          [Wind(east_m_s=1.0, gust_m_s=0.5, seed=4)], [ThrustLoss(rotor=4, efficiency=0.6, onset_s=2.0)]]


@pytest.mark.parametrize("fc", ["pd", "px4"])
def test_batch_rows_equal_single_runs_bitwise(fc: str) -> None:
    """Vectorization and the worker threads change nothing: row i == vehicle i flown alone."""
    many = FAULTS * 40  # 200 vehicles: large enough for the threaded path
    batch = fly(make_engine(many, fc=fc), reference=_line, duration_s=4.0)
    for i, faults in enumerate(FAULTS):
        alone = fly(make_engine([faults], fc=fc), reference=_line, duration_s=4.0)
        assert np.array_equal(batch.position[:, i], alone.position[:, 0])
        assert np.array_equal(batch.position[:, i + len(FAULTS)], alone.position[:, 0])


def test_runs_are_repeatable_and_faults_matter() -> None:
    a = fly(make_engine(FAULTS), reference=_line, duration_s=3.0)
    b = fly(make_engine(FAULTS), reference=_line, duration_s=3.0)
    assert np.array_equal(a.position, b.position)
    dev = np.abs(a.position[-1, :, 1:] - [0.0, -1.0]).max(axis=1)
    assert dev[0] < 0.01
    assert (dev[1:4] > 0.02).all()


def test_closed_loop_steering_sees_the_state_each_step() -> None:
    """A steering callback gets step k and the engine at t_k; its setpoints are what is flown."""
    seen: list[tuple[int, float]] = []

    def steer(k: int, engine: Engine) -> Setpoints:
        seen.append((k, engine.t))
        return Setpoints(position=engine.position + np.array([0.1, 0.0, 0.0]))

    h = fly(make_engine([[]]), steer, duration_s=1.0, setpoint_rate_hz=20.0)
    assert [k for k, _ in seen] == list(range(20))
    assert [t for _, t in seen] == pytest.approx([k * 0.05 for k in range(20)])
    assert np.allclose(h.setpoint_position[:, 0], h.position[:-1, 0] + [0.1, 0.0, 0.0])
    assert h.position[-1, 0, 0] > 0.1  # it chased the carrot north (0.2 m/s at kp = 2 1/s)


def test_clone_a_state_and_fly_it_forward_identically() -> None:
    """A copied state flies the same future (the oracle of the evaluator relies on it)."""
    e = make_engine([[ThrustLoss(rotor=3, efficiency=0.7)]])
    fly(e, reference=_line, duration_s=2.0)
    saved = e.state.copy()
    first = fly(e, reference=_line, duration_s=1.0).position
    e.state = saved.take([0, 0, 0])
    e.n = 3
    again = fly(e, reference=_line, duration_s=1.0).position
    for i in range(3):
        assert np.array_equal(again[:, i], first[:, 0])


def test_rates_must_divide() -> None:
    with pytest.raises(ValueError, match="must divide the physics rate"):
        fly(make_engine([[]]), reference=_line, duration_s=1.0, setpoint_rate_hz=30.0)
