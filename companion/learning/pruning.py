"""The paper's data pruning: k-means over a bounded history, the real sample nearest each centroid."""

from __future__ import annotations

import warnings

import numpy as np
import numpy.typing as npt
from sklearn.cluster import KMeans
from sklearn.exceptions import ConvergenceWarning

Array = npt.NDArray[np.float64]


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
    with warnings.catch_warnings():  # duplicate points (hover) make fewer distinct clusters
        warnings.simplefilter("ignore", ConvergenceWarning)
        km = KMeans(n_clusters=k, n_init=1, max_iter=50, algorithm="lloyd", random_state=seed)
        km.fit(recent)
    d = ((recent[:, None, :] - km.cluster_centers_[None, :, :]) ** 2).sum(axis=2)  # (n, k)
    nearest = np.unique(np.argmin(d, axis=0))
    return (start + nearest).astype(np.intp)
