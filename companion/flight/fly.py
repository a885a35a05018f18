"""One flight: connect, take off, go to the start, fly the mission with the Tracker, end action.

Everything that can be checked is checked before arming (the mission, the model, the log
directory, the relearn worker). From arming on, every way the flight can end goes through the
Supervisor (companion/flight/supervisor.py): one commanded safe action, its reason published,
an exit code per kind. Every setpoint step, in the transfer as in the mission, first checks
that the companion still has the vehicle (Offboard, armed), that telemetry is alive and that
the vehicle is inside the deviation corridor about its path.

During the mission four tasks run under one TaskGroup, beside the telemetry streams:
  control   every setpoint period on a monotonic deadline: the latest telemetry, the Tracker's
            step, the setpoint; relearning is handed to the relearn worker (a process) and the
            new model swapped in when ready, never delaying a setpoint
  watchdog  MAVSDK keeps re-sending the last setpoint at 20 Hz, so if control stalls PX4's
            offboard-loss failsafe never fires: after `watchdog_s` without a step, command Hold
  link      no position telemetry for `link_timeout_s`: the flight controller is gone
  commands  ground commands (hold, land, abort), and the ground link task's health
A task that raises ends the flight as a failure, in Hold.
"""

from __future__ import annotations

import asyncio
import contextlib
import gc
import logging
import math
import threading
import time
from collections.abc import AsyncIterator, Awaitable, Callable, Coroutine
from concurrent.futures import Future
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import numpy.typing as npt

from companion.config import load_tracker_config, method_for
from companion.flight.flightlog import FlightLog, log_name, mission_header
from companion.flight.link import FCLink, LinkError
from companion.flight.relearner import Relearner, RelearnerError
from companion.flight.supervisor import (
    Breach,
    FlightEnded,
    FlightError,
    Supervisor,
    check_log_dir,
    off_segment,
    outside_control,
)
from companion.ground.mqtt import GroundLink, MqttConfig
from companion.learning.model import Model, ModelError, load_model
from companion.metrics import path_deviation, tracking_error
from companion.mission import Mission
from companion.missioncheck import DEFAULT_VEHICLE, check_mission, load_limits
from companion.modes import FlyMethod
from companion.tracker import Command, StepDriver, Tracker
from companion.trajectory import through
from mtcommon.data import params_dir

Array = npt.NDArray[np.float64]
T = TypeVar("T")
log = logging.getLogger("companion.fly")
# `companion fly --method` to the method in params/companion.yaml: `rule` is the evaluator's
# no_predictor variant (the paper's PID rule on the observed deviation, its tuned gains), the
# honest non-learned baseline
METHODS = {FlyMethod.NONE: "none", FlyMethod.PAPER: "paper", FlyMethod.RULE: "no_predictor",
           FlyMethod.BEST: "best"}
TRANSFER_SPEED_M_S = 0.5  # to the mission's start, uncorrected
SETTLE_S = 1.0  # held at the goal after the mission
SETTLED_M, SETTLED_M_S = 0.03, 0.05  # at the start: within 3 cm and 5 cm/s ...
SETTLE_MAX_S = 10.0  # ... or this long (simulated s): a slow cascade's integrators converge


__all__ = ["FlightConfig", "FlightEnded", "FlightError", "FlightResult", "fly", "prepare"]


class GroundCommand(Exception):  # noqa: N818 - a request, not an error
    """hold, land or abort, received over MQTT while commands are enabled."""


@dataclass(frozen=True)
class FlightConfig:
    url: str
    mission: Mission
    method: str = "best"  # a FlyMethod's name (none, paper, rule or best), checked by prepare
    model: Path | None = None  # the meta-trained artifact (default: the shipped one for fc)
    fc_profile: str = "px4"  # which tuned gains and look-ahead profile (px4 for a real PX4)
    log_dir: Path = Path("logs")
    vehicle: str = "vehicle"
    fault: str = "none"  # a label for the log's name
    time_scale: float = 1.0  # the SITL's speed factor: simulated seconds per wall second
    watchdog_s: float = 0.5
    link_timeout_s: float = 1.5  # no position telemetry for this long (wall s): the FC is gone
    allow_uncorrected: bool = False  # fly method none when the model cannot be loaded
    mqtt: MqttConfig | None = None  # the ground link, off unless configured
    corridor_m: float | None = None  # deviation corridor about the path (None: params' flight)
    # more `# key: value` lines for the flight log, what the caller knows and the companion
    # cannot (the demo: the fault's description and onset, from the SITL it started)
    log_meta: tuple[tuple[str, str], ...] = ()
    airframe: str = DEFAULT_VEHICLE  # whose limits the mission is checked against (before arming)


@dataclass(frozen=True)
class FlightResult:
    log: Path
    avg_dev_cm: float
    max_dev_cm: float
    track_err_cm: float
    relearns: int
    steps: int
    period_jitter_ms_p99: float  # |actual setpoint period - nominal|, wall time
    method: FlyMethod
    period_jitter_ms_p50: float = math.nan
    cpu_share: float = math.nan  # CPU seconds per wall second over the mission (1 = a core)
    ended_by: str = "mission"  # or "ground: land" / "ground: hold"
    mqtt_dropped: int = 0  # ground messages lost to a full queue while the broker was away
    relearn_workers_lost: int = 0  # relearn workers that died in flight (the flight flew on)


def default_model(method: FlyMethod, fc_profile: str) -> Path:
    name = {FlyMethod.PAPER: f"paper-table1-{fc_profile}",
            FlyMethod.BEST: f"broad-state-{fc_profile}"}[method]
    return params_dir() / "models" / name


def prepare(cfg: FlightConfig) -> tuple[Tracker, FlyMethod]:
    """The Tracker for this flight, or FlightError before anything flies."""
    if cfg.method not in METHODS:
        raise FlightError(f"unknown method {cfg.method!r} ({', '.join(METHODS)})")
    report = check_mission(cfg.mission, load_limits(cfg.airframe),
                           lambda keys: f"mission {cfg.mission.name}: {'.'.join(map(str, keys))}")
    if report.errors:  # the CLI has said it by file and line already; a library caller hears it here
        raise FlightError("refusing to take off: " + "; ".join(report.errors))
    tcfg = load_tracker_config()
    method_name = chosen = FlyMethod(cfg.method)
    model: Model | None = None
    if method_for(tcfg, METHODS[chosen], cfg.fc_profile).uses_predictor:
        path = cfg.model or default_model(chosen, cfg.fc_profile)
        try:
            model = load_model(path, dt=tcfg.dt)
        except ModelError as exc:
            if not cfg.allow_uncorrected:
                raise FlightError(f"refusing to take off: {exc} (--allow-uncorrected flies "
                                  "without correction)") from None
            log.warning("model unusable (%s): flying uncorrected as allowed", exc)
            method_name = FlyMethod.NONE
    method = method_for(tcfg, METHODS[method_name], cfg.fc_profile)
    tracker = Tracker(cfg.mission.trajectory(), method, tcfg,
                      model=model if method.uses_predictor else None)
    # load the compiled closest-point kernel now, not on the first control step
    tracker.trajectory.closest(tracker.trajectory.position(0.0), s_hint=0.0, window_m=1.0)
    return tracker, method_name


async def _stream(fc: FCLink, duration_s: float, dt: float, scale: float,
                  setpoint: Callable[[float], tuple[Array, Array]], guard: Callable[[], None],
                  until: Callable[[], bool] = lambda: False) -> None:
    """Send setpoint(t) every dt (simulated) for duration_s, or until `until()` holds, on a
    monotonic deadline; `guard()` first at every step (it raises Breach)."""
    start = time.monotonic()
    k = 0
    while k * dt <= duration_s and not until():
        guard()
        r, r_v = setpoint(k * dt)
        await fc.send(r, r_v)
        k += 1
        await asyncio.sleep(max(0.0, start + k * dt / scale - time.monotonic()))


async def _settle(fc: FCLink, start: Array, dt: float, scale: float,
                  guard: Callable[[], None]) -> None:
    """Hold the start until the vehicle is still there for half a second (at most SETTLE_MAX_S):
    the mission's first second then begins from rest, as it was planned."""
    still = {"s": 0.0}

    def settled() -> bool:
        near = np.linalg.norm(fc.cells.position - start) < SETTLED_M
        slow = np.linalg.norm(fc.cells.velocity) < SETTLED_M_S
        still["s"] = still["s"] + dt if near and slow else 0.0
        return still["s"] >= 0.5

    await _stream(fc, SETTLE_MAX_S, dt, scale, lambda _t: (start, np.zeros(3)), guard,
                  until=settled)


async def fly(cfg: FlightConfig, progress: Callable[[str], None] | None = None) -> FlightResult:
    """Fly `cfg`; FlightError when refused before arming, FlightEnded (its kind and exit code)
    when the flight ended early in a safe state."""
    say = progress or (lambda s: log.info("%s", s))
    tracker, method_name = prepare(cfg)  # refuses a bad model before connecting
    check_log_dir(cfg.log_dir)  # and a log directory that cannot take a file
    try:
        relearner = Relearner() if tracker.meta_model is not None else None
    except RelearnerError as exc:
        raise FlightError(f"refusing to take off: {exc}") from None
    async with contextlib.AsyncExitStack() as stack:  # the ground link closes after the relearner
        ground = (await stack.enter_async_context(GroundLink(cfg.mqtt)) if cfg.mqtt is not None
                  else None)
        try:
            return await _fly(cfg, tracker, method_name, relearner, say, ground,
                              ground.task if ground is not None else None)
        except FlightError as exc:
            if ground is not None and not isinstance(exc, FlightEnded):  # ended: published already
                ground.event("ended", kind="refused", reason=str(exc), exit_code=exc.exit_code)
            raise
        finally:
            if relearner is not None:
                relearner.shutdown()


async def _obeying(ground: GroundLink | None, phase: Awaitable[T]) -> T:
    """Run a phase before the mission (take-off, offboard start, transfer, settle) so that a
    ground command accepted meanwhile interrupts it at once, as it interrupts the mission."""
    if ground is None:
        return await phase
    step = asyncio.ensure_future(phase)
    command = asyncio.ensure_future(ground.next_command())
    await asyncio.wait([step, command], return_when=asyncio.FIRST_COMPLETED)
    if command.done():
        step.cancel()
        await asyncio.gather(step, return_exceptions=True)
        raise GroundCommand(command.result())
    command.cancel()
    return step.result()


async def _ended_before_mission(fc: FCLink, sup: Supervisor, command: str,
                                stage: Callable[[str, str], None], cfg: FlightConfig,
                                method: FlyMethod) -> FlightResult:
    """A ground command during take-off, the offboard start or the transfer: obeyed there (no
    flight log yet). abort ends as every abort does (Hold, exit 3). PX4 denies Land and Hold
    only to a disarmed vehicle: denied and not in the air, it never left the ground."""
    if command == "abort":
        raise await sup.end("ground-abort", "aborted by a ground command before the mission")
    path = cfg.log_dir / log_name(cfg.vehicle, cfg.mission.name, method, cfg.fault)
    stage("end", f"ground command {command} before the mission; end action {command}")
    try:
        await (fc.land() if command == "land" else fc.hold())
    except LinkError as exc:
        if fc.cells.in_air:
            raise await sup.end("failure", f"the ground command's {command} failed: {exc}") from None
        stage("ended", "still on the ground: not taking off")
    else:
        stage("ended", f"{command} complete")
    nan = math.nan
    return FlightResult(path, nan, nan, nan, 0, 0, nan, method, ended_by=f"ground: {command}")


async def _check_fence(fc: FCLink, cfg: FlightConfig) -> None:
    """The mission against the connected autopilot's own geofence, before arming (the offline
    check knows only the SITL's defaults). An autopilot that does not answer keeps those."""
    try:
        horizontal, vertical = await fc.geofence()
    except LinkError as exc:
        log.warning("the autopilot's geofence is unknown (%s): checked against the defaults", exc)
        return
    limits = replace(load_limits(cfg.airframe), fence_horizontal_m=horizontal,
                     fence_ceiling_m=vertical)
    report = check_mission(cfg.mission, limits,
                           lambda keys: f"mission {cfg.mission.name}: {'.'.join(map(str, keys))}")
    if report.errors:
        raise FlightError("refusing to take off: the mission against the autopilot's geofence "
                          f"(GF_MAX_HOR_DIST {horizontal:g} m, GF_MAX_VER_DIST {vertical:g} m): "
                          + "; ".join(report.errors))


async def _fly(cfg: FlightConfig, tracker: Tracker, method_name: FlyMethod,
               relearner: Relearner | None, say: Callable[[str], None],
               ground: GroundLink | None, ground_task: asyncio.Task[None] | None) -> FlightResult:
    view = _Now()  # what the ground's telemetry shows of the flight's side

    def stage(name: str, text: str) -> None:
        say(text)
        view.phase = _PHASES.get(name, view.phase)
        if ground is not None:
            ground.event("stage", stage=name, text=text)

    mission, dt = cfg.mission, tracker.dt
    async with FCLink(cfg.url, connect_timeout_s=30.0, clock_scale=cfg.time_scale) as fc, \
            _pilot_view(fc, ground, cfg, view):
        sup = Supervisor(fc, ground)
        early = ground.take_command() if ground is not None else None
        if early is not None:  # accepted while connecting: refused here, before anything flies
            raise FlightError(f"ground command {early!r} before take-off: not taking off")
        await _check_fence(fc, cfg)
        stage("connected", f"connected to {cfg.url}; arming and taking off to "
              f"{mission.takeoff_altitude_m} m")
        try:  # a ground command ends take-off and the offboard start at once
            await _obeying(ground, fc.arm_and_take_off(mission.takeoff_altitude_m))
            await _obeying(ground, fc.start_offboard(
                fc.cells.position.copy(), np.zeros(3),  # 0.5 s simulated
                period_s=dt / cfg.time_scale, lead_s=0.5 / cfg.time_scale))
        except GroundCommand as cmd:
            return await _ended_before_mission(fc, sup, str(cmd), stage, cfg, method_name)
        except asyncio.CancelledError:
            if not fc.armed_by_us:
                raise
            raise sup.signalled() from None
        except Exception as exc:
            if not fc.armed_by_us:  # nothing flew: refused, as a bad model is
                raise FlightError(f"refusing to take off: {exc}") from None
            raise await sup.end("takeoff", f"take-off failed: {exc}") from None
        try:
            try:
                flown = await _offboard(fc, cfg, tracker, method_name, relearner, ground,
                                        ground_task, stage, view)
            except GroundCommand as cmd:  # during the transfer or the settling
                return await _ended_before_mission(fc, sup, str(cmd), stage, cfg, method_name)
            end_action = flown.end_action
            stage("end", f"mission done ({flown.ended_by}); end action {end_action}")
            view.phase, view.command = _END_PHASES.get(end_action, end_action), None
            try:
                if end_action == "land":
                    await fc.land()
                elif end_action == "return":
                    await fc.return_to_launch()
                else:
                    await fc.hold()
            except Exception as exc:
                raise Breach("failure", f"the end action {end_action} failed: {exc}") from None
        except asyncio.CancelledError:  # SIGTERM or Ctrl-C: never leave the FC on a stale setpoint
            raise sup.signalled() from None
        except Breach as b:
            raise await sup.end(b.kind, b.reason, b.commanded) from None
        except Exception as exc:  # anything else: the companion failed
            raise await sup.end("failure", f"{type(exc).__name__}: {exc}") from None
        stage("ended", f"{end_action} complete")
        if ground is not None:  # as every other ending is (supervisor.py)
            ground.event("ended", kind="completed", reason=f"{flown.ended_by}: {end_action} "
                         "complete", exit_code=0)
    result = _result(flown.log, tracker, flown.periods, method_name, cfg.time_scale)
    return replace(result, ended_by=flown.ended_by, cpu_share=flown.cpu_share,
                   mqtt_dropped=ground.dropped if ground is not None else 0,
                   relearn_workers_lost=relearner.lost if relearner is not None else 0)


@dataclass(frozen=True)
class _Flown:
    """What the offboard part of a flight that ended normally hands to its end."""

    log: FlightLog
    periods: list[float]
    end_action: str
    ended_by: str
    cpu_share: float


class _Guard:
    """The per-step checks: the companion still has the vehicle, telemetry is alive, the
    vehicle is inside the corridor. Each raises Breach."""

    def __init__(self, fc: FCLink, corridor_m: float, link_timeout_s: float) -> None:
        self.fc, self.corridor_m, self.link_timeout_s = fc, corridor_m, link_timeout_s

    def __call__(self, off_path_m: float) -> None:
        who = outside_control(self.fc)
        if who is not None:
            raise Breach("outside-control", who)
        if self.fc.cells.landed_state == "ON_GROUND":  # in Offboard, armed: a path underground
            raise Breach("ground-contact", "touched the ground in Offboard at down "
                         f"{self.fc.cells.position[2]:+.2f} m from home (NED): is the path "
                         "below the ground?")
        silent = time.monotonic() - self.fc.cells.position_at
        if silent > self.link_timeout_s:
            raise Breach("link-lost", f"lost the flight controller: no telemetry for {silent:.1f} s")
        if off_path_m > self.corridor_m:  # NaN (a telemetry glitch) is not a breach
            raise Breach("corridor", f"left the {self.corridor_m:g} m corridor about the path "
                                     f"({off_path_m:.2f} m off)")


async def _offboard(fc: FCLink, cfg: FlightConfig, tracker: Tracker, method_name: FlyMethod,
                    relearner: Relearner | None, ground: GroundLink | None,
                    ground_task: asyncio.Task[None] | None,
                    stage: Callable[[str, str], None], view: _Now) -> _Flown:
    """In Offboard: the transfer to the start, the settling, the mission. Breach or
    GroundCommand("abort") end it early."""
    mission, traj, dt = cfg.mission, tracker.trajectory, tracker.dt
    corridor = cfg.corridor_m if cfg.corridor_m is not None else tracker.cfg.flight.corridor_m
    guard = _Guard(fc, corridor, cfg.link_timeout_s)
    here, start = fc.cells.position.copy(), traj.position(0.0)
    distance = float(np.linalg.norm(start - here))
    if distance > 0.05:
        stage("offboard", f"offboard; transfer {distance:.1f} m to the mission start")
        view.phase = "transfer"
        leg = through(np.array([here, start]), speeds=TRANSFER_SPEED_M_S)
        await _obeying(ground, _stream(fc, leg.duration, dt, cfg.time_scale,
                                       lambda t: (leg.position(t), leg.sample(t)[1]),
                                       lambda: guard(off_segment(fc.cells.position, here,
                                                                 start))))
    view.phase = "settle"
    await _obeying(ground, _settle(fc, start, dt, cfg.time_scale,
                                   lambda: guard(off_segment(fc.cells.position, start, start))))
    stage("mission", f"flying {mission.name} ({traj.duration:.1f} s) with method {method_name}")
    path = cfg.log_dir / log_name(cfg.vehicle, mission.name, method_name, cfg.fault)
    flightlog = FlightLog(path, {"vehicle": cfg.vehicle, "mission": mission.name,
                                 "method": method_name, "fault": cfg.fault,
                                 "fc_profile": cfg.fc_profile, "rate_hz": f"{1 / dt:g}",
                                 "time_scale": f"{cfg.time_scale:g}",
                                 # positions in the log are NED from home; home in the
                                 # autopilot's local frame, m (its origin is the first fix)
                                 "frame": "NED from home",
                                 "home_local_ned_m": " ".join(f"{x:.3f}" for x in fc.home),
                                 **mission_header(mission, fc.clock.now(time.monotonic())),
                                 **dict(cfg.log_meta)})
    periods: list[float] = []
    end_action: str = mission.end_action
    ended_by = "mission"
    cpu0, wall0 = time.process_time(), time.monotonic()
    try:
        try:
            await _mission(fc, tracker, flightlog, cfg, traj.duration + SETTLE_S, relearner,
                           ground, ground_task, periods, guard, view)
        except GroundCommand as cmd:
            if str(cmd) == "abort":
                raise Breach("ground-abort", "aborted by a ground command") from None
            end_action, ended_by = str(cmd), f"ground: {cmd}"
    except BaseException:
        with contextlib.suppress(OSError):  # the log may be what failed
            flightlog.close()
        raise
    try:
        flightlog.close()
    except OSError as exc:
        raise Breach("failure", f"the flight log {path} failed: {exc}") from None
    # the whole process's CPU (MAVSDK's threads included, the relearn process not)
    cpu_share = (time.process_time() - cpu0) / max(time.monotonic() - wall0, 1e-9)
    return _Flown(flightlog, periods, end_action, ended_by, cpu_share)


async def _mission(fc: FCLink, tracker: Tracker, flightlog: FlightLog, cfg: FlightConfig,
                   duration_s: float, relearner: Relearner | None, ground: GroundLink | None,
                   ground_task: asyncio.Task[None] | None, periods: list[float],
                   guard: _Guard, view: _Now) -> None:
    dt, scale = tracker.dt, cfg.time_scale
    state: dict[str, float | bool] = {"last_tick": time.monotonic()}
    finished = asyncio.Event()

    async def control() -> None:
        # the one step driver (companion/tracker/driver.py), as the evaluator's: a model asked
        # after observing step k is looked for from step k + 1 on, in the relearn worker
        driver = StepDriver(tracker, relearner, install_delay_steps=1)
        t0 = time.monotonic()
        last_send = None
        k = 0
        while k * dt <= duration_s and not state.get("done"):
            deadline = t0 + k * dt / scale
            late_ms = (time.monotonic() - deadline) * 1e3
            state["last_tick"] = time.monotonic()
            p, v = fc.cells.position.copy(), fc.cells.velocity.copy()
            sample_at, valid_s = fc.cells.position_at, fc.cells.position_valid_s
            begin = time.perf_counter()
            age_s = fc.sample_age_s()  # the estimate's delay and the link's, autopilot seconds
            stepped = driver.step(k * dt, p, v, age_s)
            cmd, relearned = stepped.command, stepped.relearned
            if relearner is not None and not relearner.news.empty():
                _relearn_news(relearner.news.get_nowait(), ground, k * dt)
            step_ms = (time.perf_counter() - begin) * 1e3
            guard(float(np.linalg.norm(cmd.d)))  # before sending: a breach sends nothing more
            await fc.send(cmd.r, cmd.r_v)
            now = time.monotonic()
            latency_ms = (now - sample_at) * 1e3
            if last_send is not None:
                periods.append(now - last_send)
            last_send = now
            try:
                flightlog.step(cmd, p, v, relearned=relearned, step_ms=step_ms,
                               late_ms=late_ms, latency_ms=latency_ms, age_ms=1e3 * age_s,
                               fc_time_s=valid_s)
            except OSError as exc:  # a full disk, a failing card: the flight cannot be recorded
                raise Breach("failure", f"the flight log {flightlog.path} failed: {exc}") from None
            view.command = cmd  # the ground's telemetry task reads the newest
            if ground is not None:
                _report(ground, cmd, relearned)
            k += 1
            await asyncio.sleep(max(0.0, t0 + k * dt / scale - time.monotonic()))
        state["done"] = True
        finished.set()

    async def watchdog() -> None:
        fired: asyncio.Future[object] = asyncio.wrap_future(dog.fired)
        ended: asyncio.Future[object] = asyncio.ensure_future(finished.wait())
        await asyncio.wait([fired, ended], return_when=asyncio.FIRST_COMPLETED)
        ended.cancel()
        if fired.done():
            raise Breach("failure", dog.message, dog.commanded)
        fired.cancel()

    async def commands() -> None:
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
            state["done"] = True  # the control loop ends at its next step
            raise GroundCommand(getter.result())
        getter.cancel()
        if ground_task is not None and ground_task.done() and not finished.is_set():
            died = None if ground_task.cancelled() else ground_task.exception()
            raise Breach("failure", f"the ground link task ended mid-flight: {died!r}")

    async def link() -> None:
        while "done" not in state:
            silent = time.monotonic() - fc.cells.position_at
            if silent > cfg.link_timeout_s:
                raise Breach("link-lost",
                             f"lost the flight controller: no telemetry for {silent:.1f} s")
            await asyncio.sleep(0.1)

    # Everything allocated so far (MAVSDK, numpy, the models) is moved out of the collector's
    # reach: a full collection over it stalled the loop by tens of milliseconds (measured).
    gc.collect()
    gc.freeze()
    # The watchdog's clock starts now, not before the collection: with twelve SITL+companion
    # pairs on two cores the collection alone took over 0.5 s and the watchdog commanded Hold
    # at the first step of half the fleet (companion fleet, measured).
    state["last_tick"] = time.monotonic()
    dog = Watchdog(fc, state, cfg.watchdog_s)
    dog.start()
    try:
        async with asyncio.TaskGroup() as tg:
            for name, task in (("control", control), ("watchdog", watchdog), ("link", link),
                               ("ground-commands", commands)):
                tg.create_task(_watched(name, task()), name=name)
    except BaseExceptionGroup as group:
        _uncancel_parent()
        if dog.fired.done():  # it commanded Hold already: a stalled loop also starves telemetry
            raise Breach("failure", dog.message, dog.commanded) from None
        raise _first(group) from None
    finally:
        state["done"] = True
        gc.unfreeze()
        dog.join(timeout=1.0)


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
    """The step's events (telemetry goes out at its own rate: _pilot_view)."""
    if relearned:
        ground.event("relearn", t=cmd.t)
    if cmd.valid is False:
        ground.event("invalidation", t=cmd.t)
    if cmd.fallback:
        ground.event("fallback", t=cmd.t)


@dataclass
class _Now:
    """The flight's side of the ground's telemetry: its phase and the newest mission step."""

    phase: str = "connecting"
    command: Command | None = None  # during the mission only


# stage events -> the phase telemetry names until the next one (take-off's two come from the
# link: arming, takeoff); the end action's phase is set where it is commanded
_PHASES = {"connected": "preflight", "offboard": "offboard", "mission": "mission",
           "end": "end", "ended": "ended"}
_END_PHASES = {"land": "landing", "return": "return", "hold": "hold"}


@contextlib.asynccontextmanager
async def _pilot_view(fc: FCLink, ground: GroundLink | None, cfg: FlightConfig,
                      now: _Now) -> AsyncIterator[None]:
    """While connected: the autopilot's STATUSTEXT as events, and telemetry at telemetry_hz
    (simulated: the SITL's speed scales it, as the mission's steps) in every phase."""
    if ground is None or cfg.mqtt is None:
        yield
        return
    fc.on_status_text = lambda severity, text: ground.event(
        "autopilot", severity=severity.lower(), text=text)
    period_s = 1.0 / (cfg.mqtt.telemetry_hz * cfg.time_scale)

    async def publish() -> None:
        due = time.monotonic()
        while True:
            ground.publish("telemetry", telemetry(fc, now))
            due += period_s
            await asyncio.sleep(max(0.0, due - time.monotonic()))

    task = asyncio.create_task(publish(), name="mqtt-telemetry")
    try:
        yield
    finally:
        ground.publish("telemetry", telemetry(fc, now))  # the state it ended in
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)
        fc.on_status_text = None


def telemetry(fc: FCLink, now: _Now) -> dict[str, Any]:
    """One telemetry message: the vehicle as the autopilot reports it, in every phase, and the
    mission step's setpoint, prediction and deviation (null outside the mission). SI units."""
    c, cmd = fc.cells, now.command
    phase = fc.activity if now.phase == "preflight" and fc.activity != "connecting" else now.phase
    return {
        "phase": phase, "flight_mode": c.flight_mode, "armed": c.armed, "in_air": c.in_air,
        "landed_state": c.landed_state, "position_m": c.position, "velocity_m_s": c.velocity,
        "latitude_deg": c.latitude_deg, "longitude_deg": c.longitude_deg,
        "altitude_amsl_m": c.altitude_amsl_m, "altitude_relative_m": c.altitude_relative_m,
        "battery_v": c.battery_v, "battery_remaining_pct": c.battery_remaining_pct,
        "health_all_ok": c.healthy, "armable": c.armable,
        "t_mission": None if cmd is None else cmd.t,
        "setpoint_m": None if cmd is None else cmd.r,
        "setpoint_velocity_m_s": None if cmd is None else cmd.r_v,
        "desired_m": None if cmd is None else cmd.p_d,
        "prediction_m": None if cmd is None else cmd.prediction,
        "deviation_m": None if cmd is None else cmd.d,
        "tracker_phase": None if cmd is None else cmd.phase,
    }


class Watchdog(threading.Thread):
    """A thread, not a task: a control step that blocks the event loop (not just one that
    awaits forever) must still end in Hold. It reads the control task's last tick and, past
    the limit, commands Hold through MAVSDK's synchronous plugin, then wakes the loop."""

    def __init__(self, fc: FCLink, state: dict[str, float | bool], limit_s: float) -> None:
        super().__init__(name="watchdog", daemon=True)
        self.fc, self.state, self.limit_s = fc, state, limit_s
        self.fired: Future[object] = Future()
        self.message = ""
        self.commanded: str | None = None  # "commanded Hold" when its Hold went out
        self.held_at: float | None = None

    def run(self) -> None:
        while not self.state.get("done"):
            stalled = time.monotonic() - float(self.state["last_tick"])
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


def _result(log: FlightLog, tracker: Tracker, periods: list[float], method: FlyMethod,
            scale: float) -> FlightResult:
    """The flight's figures, from what its log kept in memory."""
    p = np.array(log.p).reshape(-1, 3)
    t = np.array(log.t)
    traj = tracker.trajectory
    ok = np.isfinite(p).all(axis=1)
    dev = path_deviation(traj, p[ok]) if ok.any() else np.full(1, np.nan)
    track = tracking_error(traj, t[ok], p[ok]) if ok.any() else np.full(1, np.nan)
    nominal = tracker.dt / scale  # the wall-clock period
    jitter = np.abs(np.array(periods) - nominal) if periods else np.zeros(1)
    return FlightResult(log.path, 100 * float(dev.mean()), 100 * float(dev.max()),
                        100 * float(track.mean()), log.relearns, int(ok.sum()),
                        1e3 * float(np.percentile(jitter, 99)), method,
                        1e3 * float(np.percentile(jitter, 50)))
