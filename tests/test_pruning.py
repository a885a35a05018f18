"""The paper's k-means data pruning: K real samples from a bounded window, seeded."""

from __future__ import annotations

import numpy as np

from companion.learning.pruning import prune


def test_picks_k_distinct_real_samples_from_the_window() -> None:
    rng = np.random.default_rng(0)
    x = rng.normal(size=(3000, 6))
    idx = prune(x, 20, seed=1, window=2000)
    assert len(idx) <= 20
    assert len(set(idx.tolist())) == len(idx)
    assert idx.min() >= 1000  # only the last 2000 samples are eligible
    assert np.array_equal(idx, prune(x, 20, seed=1, window=2000))  # seeded: repeatable


def test_clusters_cover_distinct_regimes() -> None:
    """Three tight clusters of history: the K picks include members of every one of them."""
    rng = np.random.default_rng(2)
    centers = np.array([[0.0] * 6, [5.0] * 6, [-5.0] * 6])
    x = np.concatenate([c + 0.01 * rng.normal(size=(300, 6)) for c in centers])
    idx = prune(x, 6, seed=0)
    groups = {int(i) // 300 for i in idx}
    assert groups == {0, 1, 2}


def test_short_histories_are_kept_whole_and_scale_is_applied() -> None:
    x = np.arange(30.0).reshape(10, 3)
    assert np.array_equal(prune(x, 20), np.arange(10))
    wide = np.column_stack([np.linspace(0, 1, 200), np.repeat([0.0, 1000.0], 100)])
    idx = prune(wide, 4, seed=0, scale=np.array([1.0, 1000.0]))
    assert len(idx) == 4
