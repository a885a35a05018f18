"""The estimate fit behind params/estimates/px4-sih.yaml recovers what it is given."""

from __future__ import annotations

import numpy as np
import pytest

from companion.evaluation.estimate_fit import DT_S, correlation_time, fit_group


def _gauss_markov(rng: np.random.Generator, n: int, sigma: float, tau_s: float,
                  axes: int) -> np.ndarray:
    phi = np.exp(-DT_S / tau_s)
    drive = rng.normal(0.0, sigma * np.sqrt(1 - phi * phi), (n, axes))
    x = np.empty((n, axes))
    x[0] = rng.normal(0.0, sigma, axes)
    for k in range(1, n):
        x[k] = phi * x[k - 1] + drive[k]
    return x


def test_a_gauss_markov_error_is_fitted_to_its_sigma_and_correlation_time() -> None:
    """20 minutes at 100 Hz of sigma 5 cm, tau 1.4 s (px4-sih's position_xy) on two axes: sigma
    within 10 % (the 0.2 s running mean takes a little of it), tau within 20 %."""
    rng = np.random.default_rng(3)
    err = _gauss_markov(rng, 120_000, 0.05, 1.4, 2)
    fit = fit_group(err)
    assert fit.gm_sigma == pytest.approx(0.05, rel=0.1)
    assert fit.gm_tau_s == pytest.approx(1.4, rel=0.2)


def test_white_noise_is_the_white_part_and_has_no_correlation_time() -> None:
    rng = np.random.default_rng(4)
    fit = fit_group(rng.normal(0.0, 0.01, (60_000, 2)))
    assert fit.white == pytest.approx(0.01, rel=0.05)
    assert fit.gm_sigma < 0.3 * 0.01  # what a 0.2 s mean of white noise leaves
    assert correlation_time(rng.normal(size=10_000), DT_S) <= DT_S


def test_too_short_a_record_is_refused_by_name() -> None:
    with pytest.raises(ValueError, match="too few to fit"):
        fit_group(np.zeros((50, 2)))
