"""The relearn worker: one spawned process beside the control loop, watched from both sides.

Relearning runs in its own process: k-means and the adaptation would otherwise take the GIL
from the control loop for milliseconds at a time (setpoint jitter p99 4.8 ms at 50 Hz with a
thread, measured). It is started and warmed before connecting, so a flight never waits on it.

Its death is not the flight's: a worker that dies (killed, out of memory) is noticed within
`WATCH_S` even between relearns, reported, and restarted in the background (at most
`restarts_max` times a flight); meanwhile the flight flies on with the model it has. The
worker in turn watches its parent: a `kill -9` of the companion leaves no orphan behind (the
worker exits within `PARENT_POLL_S`, and multiprocessing's resource tracker, which waits on a
pipe the worker holds, follows).
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing
import os
import queue
import signal
import sys
import threading
import time
from concurrent.futures import Future, ProcessPoolExecutor, ThreadPoolExecutor
from concurrent.futures.process import BrokenProcessPool

import numpy as np

from companion.learning.model import Model
from companion.learning.pruning import prune
from companion.tracker import Relearned, relearn
from companion.tracker.relearn import RelearnJob

log = logging.getLogger("companion.relearner")
PARENT_POLL_S = 0.2  # how often the worker checks that its parent still lives
WATCH_S = 0.25  # how often the companion checks that its worker still lives
NICE = 10  # the worker's priority: on a companion computer's few cores the control loop wins
WARM_UP_TIMEOUT_S = 120.0


class RelearnerError(RuntimeError):
    """The worker could not be started (before arming: the flight is refused)."""


def _watch_parent(parent: int) -> None:
    """In the worker: exit when the parent is gone (re-parented: getppid changes). A pipe or
    PR_SET_PDEATHSIG would do on Linux alone; polling works wherever Python runs."""
    while os.getppid() == parent:
        time.sleep(PARENT_POLL_S)
    os._exit(0)  # no clean-up to do: the job, if any, has no one to return to


def _init_worker(parent: int) -> None:
    """Lower the worker's priority (if it was not spawned low already) and watch the parent."""
    if os.getpriority(os.PRIO_PROCESS, 0) < NICE:
        os.setpriority(os.PRIO_PROCESS, 0, NICE)
    threading.Thread(target=_watch_parent, args=(parent,), name="parent-watch",
                     daemon=True).start()


def warm_up() -> int:
    """Import and run the relearning path once in the worker; its pid."""
    rng = np.random.default_rng(0)
    prune(rng.normal(size=(40, 6)), 20, seed=0)
    return os.getpid()


def _start_pool() -> tuple[ProcessPoolExecutor, int]:
    """A warm worker. On Linux, priority is per thread and a child inherits its spawning
    thread's: spawned from a thread niced first, the worker's start-up (a second of imports,
    several on a loaded machine) already yields to the control loop. A restart mid-flight at
    normal priority starved the loop past PX4's offboard timeout (measured, 2 cores loaded)."""
    if sys.platform != "linux":  # elsewhere nice is per process: it would slow the companion
        return _spawn()
    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="relearn-spawn") as ex:
        return ex.submit(_niced_spawn).result()


def _niced_spawn() -> tuple[ProcessPoolExecutor, int]:
    os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), NICE)  # this thread only
    return _spawn()


def _spawn() -> tuple[ProcessPoolExecutor, int]:
    pool = ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn"),
                               initializer=_init_worker, initargs=(os.getpid(),))
    try:
        pid = pool.submit(warm_up).result(timeout=WARM_UP_TIMEOUT_S)
    except Exception as exc:
        pool.shutdown(wait=False, cancel_futures=True)
        raise RelearnerError(f"the relearn worker did not start: {exc!r}") from None
    return pool, pid


def _stop_worker(pid: int | None) -> None:
    """The flight is over: its relearn worker need not finish a job nobody waits for (on a
    loaded machine a shutdown alone left it running for seconds)."""
    if pid is None:
        return
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.kill(pid, signal.SIGTERM)


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"  # a zombie has exited
    except FileNotFoundError:
        return False
    except OSError:  # no /proc here: signal 0 tells whether it exists
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        return True


class Relearner:
    """`submit` a relearn (None while no worker is available); `failed` when one raised.
    What happened to the worker, in words, queues in `news` for the flight to report."""

    def __init__(self, restarts_max: int = 2) -> None:
        self._pool: ProcessPoolExecutor | None
        self._pool, self.pid = _start_pool()
        self.restarts_max = restarts_max
        self.restarts = 0
        self.lost = 0  # workers that died during the flight
        self.news: queue.SimpleQueue[str] = queue.SimpleQueue()
        self._lock = threading.Lock()
        self._restarting: threading.Thread | None = None
        self._closed = threading.Event()
        threading.Thread(target=self._watch, name="relearn-watch", daemon=True).start()

    def _watch(self) -> None:
        while not self._closed.wait(WATCH_S):
            with self._lock:
                pid, pool = self.pid, self._pool
            if pool is not None and not _alive(pid):
                with self._lock:
                    if self._pool is pool:  # not replaced meanwhile
                        self.news.put(self._failed(BrokenProcessPool(f"{pid} is gone")))

    @property
    def available(self) -> bool:
        return self._pool is not None

    def submit(self, meta_model: Model, job: RelearnJob) -> Future[Relearned] | None:
        pool = self._pool
        if pool is None:
            return None
        try:
            return pool.submit(relearn, meta_model, job)
        except BrokenProcessPool as exc:  # died between two relearns
            self.failed(exc)
            return None

    def failed(self, exc: BaseException) -> None:
        """A relearn raised, or the worker was found dead. A dead worker is replaced in the
        background; any other error leaves the worker as it is."""
        with self._lock:  # the control loop and the watch thread may both find it
            self.news.put(self._failed(exc))

    def _failed(self, exc: BaseException) -> str:
        if not isinstance(exc, BrokenProcessPool):
            return f"relearn failed: {exc!r}; flying on with the current model"
        pool, self._pool = self._pool, None
        if pool is None:  # already being replaced
            return "relearn worker lost; flying on with the current model"
        self.lost += 1
        pool.shutdown(wait=False, cancel_futures=True)
        if self.restarts >= self.restarts_max:
            return (f"relearn worker {self.pid} died ({self.lost} lost); no restart left: "
                    "flying on without relearning")
        self.restarts += 1
        self._restarting = threading.Thread(target=self._restart, name="relearn-restart",
                                            daemon=True)
        self._restarting.start()
        return (f"relearn worker {self.pid} died; flying on with the current model while it "
                f"restarts ({self.restarts} of {self.restarts_max})")

    def _restart(self) -> None:
        while True:  # a worker can die in its warm-up too: that uses a restart as well
            try:
                pool, pid = _start_pool()
                break
            except RelearnerError as exc:
                with self._lock:
                    if self._closed.is_set() or self.restarts >= self.restarts_max:
                        self.news.put(f"{exc}; no restart left: flying on without relearning")
                        return
                    self.restarts += 1
                    self.news.put(f"{exc}; trying again ({self.restarts} of "
                                  f"{self.restarts_max})")
        with self._lock:
            if self._closed.is_set():  # the flight ended while it started
                pool.shutdown(wait=False, cancel_futures=True)
                _stop_worker(pid)
                return
            self.pid, self._pool = pid, pool
        self.news.put(f"relearn worker restarted (pid {pid})")

    def shutdown(self) -> None:
        with self._lock:
            self._closed.set()
            restarting = self._restarting
        if restarting is not None:
            restarting.join(timeout=5.0)
        with self._lock:
            pool, self._pool = self._pool, None
        if pool is not None:
            pool.shutdown(wait=False, cancel_futures=True)
            _stop_worker(self.pid)
