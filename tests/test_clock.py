"""The autopilot clock the companion ages its samples with (companion/flight/clock.py)."""

from __future__ import annotations

import numpy as np
import pytest

from companion.flight.clock import MAX_AGE_S, AutopilotClock


def _feed(clock: AutopilotClock, rate: float, boot_offset: float, seconds: float,
          rng: np.random.Generator) -> float:
    """TIMESYNC requests at 10 Hz of autopilot time, each delivered 1-15 ms late (local s)."""
    local = 0.0
    for k in range(round(seconds * 10)):
        autopilot = k * 0.1
        local = (autopilot - boot_offset) / rate + rng.uniform(0.001, 0.015)
        clock.stamp(autopilot, local)
    return local


@pytest.mark.parametrize("rate", [1.0, 1.8, 2.0])
def test_age_of_a_delayed_sample_from_one_way_stamps(rate: float) -> None:
    """A SITL at --speed 2 that only manages 1.8x on a loaded machine still gets its samples aged
    right: the rate is fitted, the offset is the least delayed stamp."""
    rng = np.random.default_rng(1)
    clock = AutopilotClock(scale=2.0)
    local = _feed(clock, rate, boot_offset=-5.0, seconds=3.0, rng=rng)
    now_autopilot = (local + 0.02) * rate - 5.0  # a sample read 20 ms (local) after the last stamp
    valid = now_autopilot - 0.040  # the estimate was valid 40 ms (autopilot) before
    age = clock.age(valid, local + 0.02)
    # off by at most the smallest delivery delay (1 ms local) and the fit, never by the rate
    assert age == pytest.approx(0.040, abs=0.004 * rate)


def test_unknown_or_absurd_ages_are_zero() -> None:
    clock = AutopilotClock(scale=1.0)
    assert clock.age(10.0, 100.0) == 0.0  # no stamp yet
    clock.stamp(50.0, 100.0)
    assert clock.age(None, 100.0) == 0.0
    assert clock.age(50.0 - 2 * MAX_AGE_S, 100.0) == 0.0  # a clock glitch, not a sample
    assert clock.age(50.2, 100.0) == 0.0  # from the future
    assert clock.age(49.9, 100.0) == pytest.approx(0.1)
    clock.stamp(1.0, 101.0)  # the autopilot rebooted: the old stamps are dropped
    assert clock.age(0.9, 101.0) == pytest.approx(0.1)
    with pytest.raises(ValueError, match="positive"):
        AutopilotClock(scale=0.0)
