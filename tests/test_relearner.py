"""The relearn worker process: killed, it is noticed, reported and replaced; the replacement
relearns; past its restarts the flight goes on without (that it never outlives its parent:
tests/test_flight_supervisor.py, kill -9)."""

from __future__ import annotations

import os
import queue
import signal
import time

import numpy as np

from companion.flight.fly import default_model
from companion.flight.relearner import Relearner
from companion.learning.model import load_model
from companion.modes import FlyMethod
from companion.tracker import Relearned
from companion.tracker.relearn import RelearnJob


def news_until(r: Relearner, text: str, timeout_s: float = 120.0) -> list[str]:
    """The worker's news up to the first containing `text`."""
    got: list[str] = []
    deadline = time.monotonic() + timeout_s
    while not any(text in n for n in got):
        assert time.monotonic() < deadline, got
        try:
            got.append(r.news.get(timeout=0.5))
        except queue.Empty:
            continue
    return got


def test_a_killed_worker_is_replaced_and_the_replacement_relearns() -> None:
    model = load_model(default_model(FlyMethod.PAPER, "px4"), dt=0.05)
    n_in, n_out = model.features.n_in, model.features.n_out
    rng = np.random.default_rng(3)
    job = RelearnJob(rng.normal(size=(60, n_in)), rng.normal(size=(60, n_out)) * 1e-3,
                     np.arange(60), 20, seed=0)
    r = Relearner(restarts_max=1)
    try:
        first = r.pid
        os.kill(first, signal.SIGKILL)
        got = news_until(r, "restarted")
        assert got[0].startswith(f"relearn worker {first} died"), got
        assert r.lost == 1
        assert r.pid != first
        future = r.submit(model, job)
        assert future is not None
        assert isinstance(future.result(timeout=60), Relearned)
        os.kill(r.pid, signal.SIGKILL)  # the last restart is used up: no worker any more
        assert "no restart left" in news_until(r, "no restart left")[-1]
        assert not r.available
        assert r.submit(model, job) is None
    finally:
        r.shutdown()
