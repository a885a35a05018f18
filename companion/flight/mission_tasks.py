"""The mission's four tasks, run under one TaskGroup beside the telemetry streams (MissionRun):
  control   every setpoint period on a monotonic deadline: the latest telemetry, the Tracker's
            step, the setpoint; relearning is handed to the relearn worker (a process) and the
            new model swapped in when ready, never delaying a setpoint
  watchdog  MAVSDK keeps re-sending the last setpoint at 20 Hz, so if control stalls PX4's
            offboard-loss failsafe never fires: after `watchdog_s` without a step, command Hold
            (the Watchdog thread; this task waits for it)
  link      no position telemetry for `link_timeout_s`: the flight controller is gone
  commands  ground commands (hold, land, abort), and the ground link task's health
A task that raises ends the flight as a failure, in Hold (companion/flight/fly.py ends it
through the Supervisor).
"""

from __future__ import annotations

import asyncio
import gc
import logging
import threading
import time
from collections.abc import Callable, Coroutine
from concurrent.futures import Future
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from companion.flight.flightlog import FlightLog
from companion.flight.link import FCLink
from companion.flight.relearner import Relearner
from companion.flight.supervisor import Breach
from companion.ground.mqtt import GroundLink
from companion.tracker import Command, StepDriver, Tracker

log = logging.getLogger("companion.fly")  # the flight's own log lines, as before the split


class GroundCommand(Exception):  # noqa: N818 - a request, not an error
    """hold, land or abort, received over MQTT while commands are enabled."""


@dataclass
class FlightView:
    """The flight's side of the ground's telemetry: its phase and the newest mission step."""

    phase: str = "connecting"
    command: Command | None = None  # during the mission only


@dataclass
class MissionState:
    """What the mission's tasks and the watchdog thread share."""

    last_tick: float = field(default_factory=time.monotonic)  # the control task's last step
    done: bool = False  # the mission is over (flown, or ended): every task stops


@dataclass(eq=False)
class MissionRun:
    """One mission: its parts, the state its tasks share, one method per task, and `run()`."""

    fc: FCLink
    tracker: Tracker
    flightlog: FlightLog
    relearner: Relearner | None
    ground: GroundLink | None
    ground_task: asyncio.Task[None] | None  # the ground link's task, watched for its health
    guard: Callable[[float], None]  # the per-step checks, given the deviation (raises Breach)
    view: FlightView
    duration_s: float  # simulated
    time_scale: float
    watchdog_s: float
    link_timeout_s: float
    periods: list[float] = field(default_factory=list)  # wall s between setpoints, appended
    state: MissionState = field(default_factory=MissionState, init=False)
    finished: asyncio.Event = field(default_factory=asyncio.Event, init=False)  # control done
    dog: Watchdog = field(init=False)  # started by run()

    async def run(self) -> None:
        """The four tasks under one TaskGroup; the ending they raised (a Breach before a
        ground command), or the watchdog's when it fired."""
        # Everything allocated so far (MAVSDK, numpy, the models) is moved out of the collector's
        # reach: a full collection over it stalled the loop by tens of milliseconds (measured).
        gc.collect()
        gc.freeze()
        # The watchdog's clock starts now, not before the collection: with twelve SITL+companion
        # pairs on two cores the collection alone took over 0.5 s and the watchdog commanded Hold
        # at the first step of half the fleet (companion fleet, measured).
        self.state.last_tick = time.monotonic()
        self.dog = dog = Watchdog(self.fc, self.state, self.watchdog_s)
        dog.start()
        try:
            async with asyncio.TaskGroup() as tg:
                for name, task in (("control", self.control), ("watchdog", self.watchdog),
                                   ("link", self.link), ("ground-commands", self.commands)):
                    tg.create_task(_watched(name, task()), name=name)
        except BaseExceptionGroup as group:
            _uncancel_parent()
            if dog.fired.done():  # it commanded Hold already: a stalled loop also starves telemetry
                raise Breach("failure", dog.message, dog.commanded) from None
            raise _first(group) from None
        finally:
            self.state.done = True
            gc.unfreeze()
            dog.join(timeout=1.0)

    async def control(self) -> None:
        """Every setpoint period: the Tracker's step, the checks, the setpoint, the log row."""
        fc, state, flightlog, ground = self.fc, self.state, self.flightlog, self.ground
        dt, scale = self.tracker.dt, self.time_scale
        # the one step driver (companion/tracker/driver.py), as the evaluator's: a model asked
        # after observing step k is looked for from step k + 1 on, in the relearn worker
        driver = StepDriver(self.tracker, self.relearner, install_delay_steps=1)
        t0 = time.monotonic()
        last_send = None
        k = 0
        while k * dt <= self.duration_s and not state.done:
            deadline = t0 + k * dt / scale
            late_ms = (time.monotonic() - deadline) * 1e3
            state.last_tick = time.monotonic()
            p, v = fc.cells.position.copy(), fc.cells.velocity.copy()
            sample_at, valid_s = fc.cells.position_at, fc.cells.position_valid_s
            begin = time.perf_counter()
            age_s = fc.sample_age_s()  # the estimate's delay and the link's, autopilot seconds
            stepped = driver.step(k * dt, p, v, age_s)
            cmd, relearned = stepped.command, stepped.relearned
            if self.relearner is not None and not self.relearner.news.empty():
                _relearn_news(self.relearner.news.get_nowait(), ground, k * dt)
            step_ms = (time.perf_counter() - begin) * 1e3
            self.guard(float(np.linalg.norm(cmd.d)))  # before sending: a breach sends nothing more
            await fc.send(cmd.r, cmd.r_v)
            now = time.monotonic()
            latency_ms = (now - sample_at) * 1e3
            if last_send is not None:
                self.periods.append(now - last_send)
            last_send = now
            try:
                flightlog.step(cmd, p, v, relearned=relearned, step_ms=step_ms,
                               late_ms=late_ms, latency_ms=latency_ms, age_ms=1e3 * age_s,
                               fc_time_s=valid_s)
            except OSError as exc:  # a full disk, a failing card: the flight cannot be recorded
                raise Breach("failure", f"the flight log {flightlog.path} failed: {exc}") from None
            self.view.command = cmd  # the ground's telemetry task reads the newest
            if ground is not None:
                _report(ground, cmd, relearned)
            k += 1
            await asyncio.sleep(max(0.0, t0 + k * dt / scale - time.monotonic()))
        state.done = True
        self.finished.set()

    async def watchdog(self) -> None:
        """Waits for the watchdog thread: its firing ends the flight (it commanded Hold)."""
        dog = self.dog
        fired: asyncio.Future[object] = asyncio.wrap_future(dog.fired)
        ended: asyncio.Future[object] = asyncio.ensure_future(self.finished.wait())
        await asyncio.wait([fired, ended], return_when=asyncio.FIRST_COMPLETED)
        ended.cancel()
        if fired.done():
            raise Breach("failure", dog.message, dog.commanded)
        fired.cancel()

    async def commands(self) -> None:
        """A ground command ends the mission (GroundCommand); so does the ground link task's end."""
        ground, ground_task, finished = self.ground, self.ground_task, self.finished
        if ground is None:
            await finished.wait()
            return
        getter = asyncio.ensure_future(ground.next_command())
        ended = asyncio.ensure_future(finished.wait())
        waits: list[asyncio.Future[Any]] = [getter, ended]
        if ground_task is not None:
            waits.append(ground_task)
        await asyncio.wait(waits, return_when=asyncio.FIRST_COMPLETED)
        ended.cancel()
        if getter.done():
            self.state.done = True  # the control loop ends at its next step
            raise GroundCommand(getter.result())
        getter.cancel()
        if ground_task is not None and ground_task.done() and not finished.is_set():
            died = None if ground_task.cancelled() else ground_task.exception()
            raise Breach("failure", f"the ground link task ended mid-flight: {died!r}")

    async def link(self) -> None:
        """No position telemetry for link_timeout_s: the flight controller is gone."""
        while not self.state.done:
            silent = time.monotonic() - self.fc.cells.position_at
            if silent > self.link_timeout_s:
                raise Breach("link-lost",
                             f"lost the flight controller: no telemetry for {silent:.1f} s")
            await asyncio.sleep(0.1)


def _uncancel_parent() -> None:
    """Python 3.11's TaskGroup cancels its parent when a child fails while the parent already
    waits in __aexit__, and uncancels it only before that wait (fixed in 3.12): the flight's
    task was left "cancelling", and with the ground link on, fly() then never returned from
    an ending such as outside control (tests/test_pilot_view.py; main hung there too). The
    failure is what the group raised; the stale cancel requests go."""
    task = asyncio.current_task()
    while task is not None and task.cancelling():
        task.uncancel()


async def _watched(name: str, task: Coroutine[Any, Any, None]) -> None:
    """A flight task: any exception of its own ends the flight as a failure, named."""
    try:
        await task
    except (Breach, GroundCommand):
        raise
    except Exception as exc:
        raise Breach("failure", f"the {name} task died: {type(exc).__name__}: {exc}") from exc


def _first(group: BaseExceptionGroup[BaseException]) -> BaseException:
    """The ending the tasks raised: a Breach before a ground command (both may land at once)."""
    for kind in (Breach, GroundCommand):
        for exc in group.exceptions:
            if isinstance(exc, kind):
                return exc
    return group


def _relearn_news(what: str, ground: GroundLink | None, t: float) -> None:
    """The relearn worker died or came back: logged and published, the flight flies on."""
    log.warning("%s", what)
    if ground is not None:
        ground.event("relearn_worker", t=t, text=what)


def _report(ground: GroundLink, cmd: Command, relearned: bool) -> None:
    """The step's events (telemetry goes out at its own rate: fly.py's _pilot_view)."""
    if relearned:
        ground.event("relearn", t=cmd.t)
    if cmd.valid is False:
        ground.event("invalidation", t=cmd.t)
    if cmd.fallback:
        ground.event("fallback", t=cmd.t)


class Watchdog(threading.Thread):
    """A thread, not a task: a control step that blocks the event loop (not just one that
    awaits forever) must still end in Hold. It reads the control task's last tick and, past
    the limit, commands Hold through MAVSDK's synchronous plugin, then wakes the loop."""

    def __init__(self, fc: FCLink, state: MissionState, limit_s: float) -> None:
        super().__init__(name="watchdog", daemon=True)
        self.fc, self.state, self.limit_s = fc, state, limit_s
        self.fired: Future[object] = Future()
        self.message = ""
        self.commanded: str | None = None  # "commanded Hold" when its Hold went out
        self.held_at: float | None = None

    def run(self) -> None:
        while not self.state.done:
            stalled = time.monotonic() - self.state.last_tick
            if stalled > self.limit_s:
                self.message = f"control task stalled for {stalled:.2f} s"
                try:
                    self.fc.hold_from_thread()
                    self.held_at = time.monotonic()
                    self.commanded = "commanded Hold"
                except Exception as exc:  # the link may be gone as well: the supervisor lands
                    self.message += f" (Hold failed: {exc})"
                if not self.fired.done():  # the flight may have just ended
                    self.fired.set_result(None)
                return
            time.sleep(0.02)
