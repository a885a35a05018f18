"""The one step driver of a Tracker: observe, relearn behind one interface, command.

The flight and the evaluator both drive the Tracker through `StepDriver.step`, so that what
the evaluator scores is what flies. A relearn is asked of a `Relearning` backend: in line (the
evaluator's: the result is ready on return) or in a worker process (the flight's,
companion/flight/relearner.py). Either way the same rules hold: no new relearn while one is
pending, and a model asked at step k is installed at step k + `install_delay_steps` at the
earliest (later if the worker is slower). The flight's delay is 1: its job is submitted after
observing step k and its result looked for when observing step k + 1. A delay of 0 installs an
in-line relearn before the same step's command, as the paper's loop reads (the evaluator's
tables before issue 15); the evaluator can emulate the flight with 1 (`companion eval
--relearn-delay-steps 1`).
"""

from __future__ import annotations

import time
from concurrent.futures import Future
from dataclasses import dataclass
from typing import Protocol

import numpy.typing as npt

from companion.learning.model import Model
from companion.tracker.relearn import Relearned, RelearnJob, relearn
from companion.tracker.tracker import Command, Tracker


class Relearning(Protocol):
    """Where a relearn runs: in line or in a worker."""

    @property
    def available(self) -> bool:
        """A job can be submitted now (a restarting worker cannot take one)."""
        ...

    def submit(self, meta_model: Model, job: RelearnJob) -> Future[Relearned] | None:
        """The job's future, or None if it could not be taken after all (a worker just died)."""
        ...

    def failed(self, error: BaseException) -> None:
        """A submitted job raised: the backend reports it (the flight flies on)."""
        ...


class InlineRelearning:
    """Relearn in the caller's thread: the future is done when `submit` returns."""

    available = True

    def __init__(self) -> None:
        self.seconds: list[float] = []  # wall time of each relearn, s

    def submit(self, meta_model: Model, job: RelearnJob) -> Future[Relearned] | None:
        start = time.perf_counter()
        done: Future[Relearned] = Future()
        done.set_result(relearn(meta_model, job))
        self.seconds.append(time.perf_counter() - start)
        return done

    def failed(self, error: BaseException) -> None:
        raise error  # never reached: an in-line relearn raises from submit, to the caller


@dataclass(frozen=True)
class Step:
    """What one step did."""

    command: Command
    due: bool  # the monitor asked for a relearn at this step
    relearned: bool  # a relearned model was installed at this step (before its command)
    submit_s: float  # wall time spent submitting (an in-line relearn's whole compute), s


class StepDriver:
    """Drives one Tracker step by step; `relearning` None flies without relearning."""

    def __init__(self, tracker: Tracker, relearning: Relearning | None = None,
                 install_delay_steps: int = 1) -> None:
        if install_delay_steps < 0:
            raise ValueError(f"install_delay_steps must be >= 0, got {install_delay_steps}")
        self.tracker = tracker
        self.relearning = relearning
        self.install_delay_steps = install_delay_steps
        self.k = 0  # the next step's index
        self._pending: Future[Relearned] | None = None
        self._asked_at = 0

    @property
    def pending(self) -> bool:
        return self._pending is not None

    def step(self, t: float, p: npt.ArrayLike, v: npt.ArrayLike, age_s: float = 0.0) -> Step:
        """observe -> install a ready model -> ask for a relearn if due -> command."""
        tr = self.tracker
        due = tr.observe(t, p, v, age_s)
        relearned = self._collect()
        submit_s = 0.0
        if (due and self._pending is None and self.relearning is not None
                and self.relearning.available and tr.meta_model is not None):
            start = time.perf_counter()
            self._pending = self.relearning.submit(tr.meta_model, tr.relearn_job())
            submit_s = time.perf_counter() - start
            self._asked_at = self.k
            relearned = self._collect() or relearned  # a delay of 0: before this command
        cmd = tr.command()
        self.k += 1
        return Step(cmd, due, relearned, submit_s)

    def _collect(self) -> bool:
        """Install the pending result if it is ready and old enough; True if installed."""
        job = self._pending
        if job is None or not job.done() or self.k - self._asked_at < self.install_delay_steps:
            return False
        self._pending = None
        error = job.exception()
        if error is not None:
            assert self.relearning is not None
            self.relearning.failed(error)
            return False
        self.tracker.install(job.result())
        return True
