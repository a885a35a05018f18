"""The paper's data pruning: k-means over a bounded history, the real sample nearest each centroid."""

from __future__ import annotations

import warnings

import numpy as np
import numpy.typing as npt
from sklearn.cluster import KMeans
from sklearn.exceptions import ConvergenceWarning
from threadpoolctl import ThreadpoolController

Array = npt.NDArray[np.float64]
_CONTROLLER: ThreadpoolController | None = None  # scanning the loaded libraries costs 1 ms: once


def _controller() -> ThreadpoolController:
    global _CONTROLLER  # noqa: PLW0603 - one per process, made on the first relearn
    if _CONTROLLER is None:
        _CONTROLLER = ThreadpoolController()
    return _CONTROLLER


def prune(x: Array, k: int, *, seed: int = 0, window: int | None = None,
          scale: Array | None = None) -> npt.NDArray[np.intp]:
    """Indices (into x) of k representative samples of the last `window` rows of x.

    x is clustered after dividing by `scale` (the model's input standard deviation), so that no
    term dominates by its units. Fewer than k distinct samples: all of them are returned.
    """
    n = len(x)
    start = 0 if window is None else max(0, n - window)
    recent = x[start:] if scale is None else x[start:] / scale
    if len(recent) <= k:
        return np.arange(start, n)
    # One thread: sklearn's OpenMP pool and numpy's BLAS pool spin against each other on two
    # cores (p99 over 100 ms measured), and this runs beside the control loop in flight.
    with _controller().limit(limits=1), warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)  # duplicates (hover): fewer clusters
        # Lloyd's algorithm from K random samples (Forgy), 20 rounds: 0.5 % above the inertia of
        # k-means++ with 30 rounds on 2,000 samples, at under half the cost
        km = KMeans(n_clusters=k, init="random", n_init=1, max_iter=20, algorithm="lloyd",
                    random_state=seed)
        km.fit(recent)
        c = km.cluster_centers_
        # squared distances |x|^2 - 2 x.c + |c|^2 as one matrix product: (n, k)
        d = ((recent * recent).sum(axis=1)[:, None] - 2.0 * recent @ c.T
             + (c * c).sum(axis=1)[None, :])
    nearest = np.unique(np.argmin(d, axis=0))
    return (start + nearest).astype(np.intp)
