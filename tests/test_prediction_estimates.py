"""The prediction report's test flights recorded through an estimate profile (predict-report
--estimate): what the predictor sees and must foresee is the estimate, not the truth."""

from __future__ import annotations

import numpy as np

from companion.learning.prediction import fly_scenario, naive_errors, windows
from companion.scenarios import load_scenarios


def test_a_vision_recorded_flight_is_the_estimate_and_harder_to_foresee() -> None:
    (f1,) = load_scenarios(names=["F1*-slalom"])
    truth = fly_scenario(f1, fc="pd")
    vision = fly_scenario(f1, fc="pd", estimate="vision", estimate_seed=3)
    again = fly_scenario(f1, fc="pd", estimate="vision", estimate_seed=3)
    other = fly_scenario(f1, fc="pd", estimate="vision", estimate_seed=4)
    assert np.array_equal(vision.p, again.p)  # seeded
    assert not np.array_equal(vision.p, other.p)
    # the controller flies the estimate onto the path: the recorded track lies within the
    # profile's centimetre of the truth-recorded one, not on it (vision: 1-1.5 cm correlated)
    gap_cm = 100 * np.sqrt(np.mean(np.sum((vision.p - truth.p) ** 2, axis=1)))
    assert 0.2 < gap_cm < 6.0, gap_cm
    # a constant-velocity guess one step ahead meets the estimate's white part and its
    # correlated velocity error: several times worse than on the truth (measured 0.09 -> 0.62 cm)
    ks = [k for _, k in windows(truth, 20, 5, 40)]
    err = {name: np.mean([naive_errors(f, k, 5)["constant-velocity"].one_step_cm for k in ks])
           for name, f in (("truth", truth), ("vision", vision))}
    assert err["vision"] > 2.0 * err["truth"], err
