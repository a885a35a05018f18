"""Relearning (paper IV-C.3): prune the history to K representative samples, re-adapt the
meta-trained model on them. Pure and synchronous: the evaluator calls it in line, the flight
in its relearn worker process (companion/flight/relearner.py); the same code either way."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from companion.learning.model import Model
from companion.learning.pruning import prune

Array = npt.NDArray[np.float64]


@dataclass(frozen=True)
class RelearnJob:
    x: Array  # (n, n_in) history, oldest first
    y: Array  # (n, n_out)
    steps: npt.NDArray[np.intp]  # (n,) the step each sample was taken at
    k: int  # samples to keep (K)
    seed: int  # k-means seed (the relearn count: deterministic, different every time)


@dataclass(frozen=True)
class Relearned:
    model: Model
    steps: npt.NDArray[np.intp]  # the steps whose samples it was adapted on


def relearn(meta_model: Model, job: RelearnJob) -> Relearned:
    """The meta-trained model adapted on the K samples nearest the k-means centroids."""
    idx = prune(job.x, job.k, seed=job.seed, scale=meta_model.x_std)
    return Relearned(meta_model.adapt(job.x[idx], job.y[idx]), job.steps[idx])

