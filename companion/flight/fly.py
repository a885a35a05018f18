"""One flight: connect, take off, go to the start, fly the mission with the Tracker, end action.

During the mission three tasks run under one TaskGroup, beside the telemetry streams:
  control   every setpoint period on a monotonic deadline: the latest telemetry, the Tracker's
            step, the setpoint; relearning is handed to a worker thread and the new model
            swapped in when ready, never delaying a setpoint
  watchdog  MAVSDK keeps re-sending the last setpoint at 20 Hz, so if control stalls PX4's
            offboard-loss failsafe never fires: after `watchdog_s` without a step, command Hold
  link      no position telemetry for `link_timeout_s`: the flight controller is gone
Both failures end the flight with a clear error (exit code non-zero in the CLI).
"""

from __future__ import annotations

import asyncio
import gc
import logging
import math
import multiprocessing
import os
import threading
import time
from collections.abc import Awaitable, Callable
from concurrent.futures import Executor, Future, ProcessPoolExecutor, ThreadPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TypeVar

import numpy as np
import numpy.typing as npt

from companion.config import load_tracker_config, method_for
from companion.evaluation.metrics import path_deviation, tracking_error
from companion.flight.flightlog import FlightLog, log_name
from companion.flight.link import FCLink, LinkError
from companion.ground.mqtt import GroundLink, MqttConfig
from companion.learning.model import Model, ModelError, load_model
from companion.learning.pruning import prune
from companion.mission import Mission
from companion.tracker import Command, Relearned, Tracker, relearn
from companion.trajectory import through

Array = npt.NDArray[np.float64]
T = TypeVar("T")
log = logging.getLogger("companion.fly")
METHODS = {"none": "none", "paper": "paper", "best": "best"}
TRANSFER_SPEED_M_S = 0.5  # to the mission's start, uncorrected
SETTLE_S = 1.0  # held at the goal after the mission
SETTLED_M, SETTLED_M_S = 0.03, 0.05  # at the start: within 3 cm and 5 cm/s ...
SETTLE_MAX_S = 10.0  # ... or this long (simulated s): a slow cascade's integrators converge


class FlightError(RuntimeError):
    """The flight was refused or aborted; the message says why."""


class GroundCommand(Exception):  # noqa: N818 - a request, not an error
    """hold, land or abort, received over MQTT while commands are enabled."""


@dataclass(frozen=True)
class FlightConfig:
    url: str
    mission: Mission
    method: str = "best"  # none, paper or best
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


@dataclass(frozen=True)
class FlightResult:
    log: Path
    avg_dev_cm: float
    max_dev_cm: float
    track_err_cm: float
    relearns: int
    steps: int
    period_jitter_ms_p99: float  # |actual setpoint period - nominal|, wall time
    method: str
    period_jitter_ms_p50: float = math.nan
    cpu_share: float = math.nan  # CPU seconds per wall second over the mission (1 = a core)
    ended_by: str = "mission"  # or "ground: land" / "ground: hold"
    mqtt_dropped: int = 0  # ground messages lost to a full queue while the broker was away


def default_model(method: str, fc_profile: str) -> Path:
    name = {"paper": f"paper-table1-{fc_profile}", "best": f"broad-state-{fc_profile}"}[method]
    return Path(__file__).resolve().parents[2] / "params" / "models" / name


def prepare(cfg: FlightConfig) -> tuple[Tracker, str]:
    """The Tracker for this flight, or FlightError before anything flies."""
    if cfg.method not in METHODS:
        raise FlightError(f"unknown method {cfg.method!r} (none, paper, best)")
    tcfg = load_tracker_config()
    method_name = cfg.method
    model: Model | None = None
    if cfg.method != "none":
        path = cfg.model or default_model(cfg.method, cfg.fc_profile)
        try:
            model = load_model(path, dt=tcfg.dt)
        except ModelError as exc:
            if not cfg.allow_uncorrected:
                raise FlightError(f"refusing to take off: {exc} (--allow-uncorrected flies "
                                  "without correction)") from None
            log.warning("model unusable (%s): flying uncorrected as allowed", exc)
            method_name = "none"
    method = method_for(tcfg, METHODS[method_name], cfg.fc_profile)
    tracker = Tracker(cfg.mission.trajectory(), method, tcfg,
                      model=model if method.uses_predictor else None)
    # load the compiled closest-point kernel now, not on the first control step
    tracker.trajectory.closest(tracker.trajectory.position(0.0), t_hint=0.0, window_s=1.0)
    return tracker, method_name


async def _stream(fc: FCLink, duration_s: float, dt: float, scale: float,
                  setpoint: Callable[[float], tuple[Array, Array]],
                  until: Callable[[], bool] = lambda: False) -> None:
    """Send setpoint(t) every dt (simulated) for duration_s, or until `until()` holds, on a
    monotonic deadline."""
    start = time.monotonic()
    k = 0
    while k * dt <= duration_s and not until():
        r, r_v = setpoint(k * dt)
        await fc.send(r, r_v)
        k += 1
        await asyncio.sleep(max(0.0, start + k * dt / scale - time.monotonic()))


async def _settle(fc: FCLink, start: Array, dt: float, scale: float) -> None:
    """Hold the start until the vehicle is still there for half a second (at most SETTLE_MAX_S):
    the mission's first second then begins from rest, as it was planned."""
    still = {"s": 0.0}

    def settled() -> bool:
        near = np.linalg.norm(fc.cells.position - start) < SETTLED_M
        slow = np.linalg.norm(fc.cells.velocity) < SETTLED_M_S
        still["s"] = still["s"] + dt if near and slow else 0.0
        return still["s"] >= 0.5

    await _stream(fc, SETTLE_MAX_S, dt, scale, lambda _t: (start, np.zeros(3)), until=settled)


async def fly(cfg: FlightConfig, progress: Callable[[str], None] | None = None) -> FlightResult:
    say = progress or (lambda s: log.info("%s", s))
    tracker, method_name = prepare(cfg)  # refuses a bad model before connecting
    relearner = relearn_process() if tracker.meta_model is not None else None
    ground = GroundLink(cfg.mqtt) if cfg.mqtt is not None else None
    ground_task = asyncio.create_task(ground.run(), name="mqtt") if ground else None
    try:
        return await _fly(cfg, tracker, method_name, relearner, say, ground)
    except FlightError as exc:
        if ground is not None:
            ground.event("failsafe", reason=str(exc))
        raise
    finally:
        if relearner is not None:
            relearner.shutdown(wait=False, cancel_futures=True)
        if ground is not None and ground_task is not None:
            await ground.close()
            ground_task.cancel()
            await asyncio.gather(ground_task, return_exceptions=True)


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


async def _ended_before_mission(fc: FCLink, command: str, stage: Callable[[str, str], None],
                                path: Path, method: str) -> FlightResult:
    """A ground command during take-off or the transfer: obeyed there (no flight log yet).
    PX4 denies Land and Hold only to a disarmed vehicle: denied and not in the air, the
    vehicle never left the ground, and does not now."""
    nan = math.nan
    result = FlightResult(path, nan, nan, nan, 0, 0, nan, method, ended_by=f"ground: {command}")
    action = "land" if command == "land" else "hold"  # abort: hold, and exit non-zero
    stage("end", f"ground command {command} before the mission; end action {action}")
    try:
        await (fc.land() if action == "land" else fc.hold())
    except LinkError:
        if fc.cells.in_air:
            raise
        stage("ended", "still on the ground: not taking off")
    else:
        stage("ended", f"{action} complete")
    if command == "abort":
        raise FlightError("aborted by a ground command before the mission")
    return result


def relearn_process() -> ProcessPoolExecutor:
    """Relearning in its own process: k-means and the adaptation would otherwise take the GIL
    from the control loop for milliseconds at a time (setpoint jitter p99 4.8 ms at 50 Hz with
    a thread, measured). Started and warmed before connecting, so a flight never waits on it."""
    pool = ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn"))
    pool.submit(warm_up).result(timeout=120)
    return pool


def warm_up() -> None:
    """Import and run the relearning path once in the worker, and lower its priority: on a
    companion computer's few cores the control loop must win when both want the CPU."""
    os.nice(10)
    rng = np.random.default_rng(0)
    prune(rng.normal(size=(40, 6)), 20, seed=0)


async def _fly(cfg: FlightConfig, tracker: Tracker, method_name: str,
               relearner: Executor | None, say: Callable[[str], None],
               ground: GroundLink | None) -> FlightResult:
    def stage(name: str, text: str) -> None:
        say(text)
        if ground is not None:
            ground.event("stage", stage=name, text=text)

    mission, traj, dt = cfg.mission, tracker.trajectory, tracker.dt
    start = traj.position(0.0)
    path = cfg.log_dir / log_name(cfg.vehicle, mission.name, method_name, cfg.fault)
    async with FCLink(cfg.url, connect_timeout_s=30.0, clock_scale=cfg.time_scale) as fc:
        early = ground.take_command() if ground is not None else None
        if early is not None:  # accepted while connecting: refused here, before anything flies
            raise FlightError(f"ground command {early!r} before take-off: not taking off")
        stage("connected", f"connected to {cfg.url}; arming and taking off to "
              f"{mission.takeoff_altitude_m} m")
        try:  # a ground command ends take-off, the offboard start and the transfer at once
            await _obeying(ground, fc.arm_and_take_off(mission.takeoff_altitude_m))
            here = fc.cells.position.copy()
            await _obeying(ground, fc.start_offboard(here, np.zeros(3)))
            distance = float(np.linalg.norm(start - here))
            if distance > 0.05:
                stage("offboard", f"offboard; transfer {distance:.1f} m to the mission start")
                leg = through(np.array([here, start]), speeds=TRANSFER_SPEED_M_S)
                await _obeying(ground, _stream(fc, leg.duration, dt, cfg.time_scale,
                                               lambda t: (leg.position(t), leg.sample(t)[1])))
            await _obeying(ground, _settle(fc, start, dt, cfg.time_scale))
        except GroundCommand as cmd:
            return await _ended_before_mission(fc, str(cmd), stage, path, method_name)
        stage("mission", f"flying {mission.name} ({traj.duration:.1f} s) with method "
              f"{method_name}")
        flightlog = FlightLog(path, {"vehicle": cfg.vehicle, "mission": mission.name,
                                     "method": method_name, "fault": cfg.fault,
                                     "fc_profile": cfg.fc_profile, "rate_hz": f"{1 / dt:g}",
                                     "time_scale": f"{cfg.time_scale:g}"})
        periods: list[float] = []
        end_action: str = mission.end_action
        ended_by = "mission"
        cpu0, wall0 = time.process_time(), time.monotonic()
        try:
            await _mission(fc, tracker, flightlog, cfg, traj.duration + SETTLE_S, relearner,
                           ground, periods)
        except GroundCommand as cmd:
            if str(cmd) == "abort":
                await fc.hold()
                raise FlightError("aborted by a ground command: holding") from None
            end_action, ended_by = str(cmd), f"ground: {cmd}"
        except asyncio.CancelledError:  # SIGTERM or Ctrl-C: never leave the FC on a stale setpoint
            fc.hold_from_thread()
            raise
        finally:
            flightlog.close()
            # the whole process's CPU (MAVSDK's threads included, the relearn process not)
            cpu_share = (time.process_time() - cpu0) / max(time.monotonic() - wall0, 1e-9)
        stage("end", f"mission done ({ended_by}); end action {end_action}")
        if end_action == "land":
            await fc.land()
        elif end_action == "return":
            await fc.return_to_launch()
        else:
            await fc.hold()
        stage("ended", f"{end_action} complete")
    result = _result(path, tracker, periods, method_name, cfg.time_scale)
    return replace(result, ended_by=ended_by, cpu_share=cpu_share,
                   mqtt_dropped=ground.dropped if ground is not None else 0)


async def _mission(fc: FCLink, tracker: Tracker, flightlog: FlightLog, cfg: FlightConfig,
                   duration_s: float, relearner: Executor | None, ground: GroundLink | None,
                   periods: list[float]) -> None:
    dt, scale = tracker.dt, cfg.time_scale
    pool = relearner if relearner is not None else ThreadPoolExecutor(max_workers=1)
    state: dict[str, float | bool] = {"last_tick": time.monotonic()}
    finished = asyncio.Event()
    telemetry_every = max(1, round(1.0 / (dt * cfg.mqtt.telemetry_hz))) if cfg.mqtt else 0

    async def control() -> None:
        pending: Future[Relearned] | None = None
        t0 = time.monotonic()
        last_send = None
        k = 0
        while k * dt <= duration_s and not state.get("done"):
            deadline = t0 + k * dt / scale
            late_ms = (time.monotonic() - deadline) * 1e3
            state["last_tick"] = time.monotonic()
            p, v = fc.cells.position.copy(), fc.cells.velocity.copy()
            sample_at = fc.cells.position_at
            age_s = fc.sample_age_s()  # the estimate's delay and the link's, autopilot seconds
            begin = time.perf_counter()
            due = tracker.observe(k * dt, p, v, age_s)
            relearned = False
            if pending is not None and pending.done():
                tracker.install(pending.result())
                pending, relearned = None, True
            if due and pending is None and tracker.meta_model is not None:
                pending = pool.submit(relearn, tracker.meta_model, tracker.relearn_job())
            cmd = tracker.command()
            step_ms = (time.perf_counter() - begin) * 1e3
            await fc.send(cmd.r, cmd.r_v)
            now = time.monotonic()
            latency_ms = (now - sample_at) * 1e3
            if last_send is not None:
                periods.append(now - last_send)
            last_send = now
            flightlog.step(cmd, p, v, relearned=relearned, step_ms=step_ms, late_ms=late_ms,
                           latency_ms=latency_ms, age_ms=1e3 * age_s)
            if ground is not None:
                _report(ground, cmd, p, v, k, relearned, telemetry_every)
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
            raise FlightError(dog.message)
        fired.cancel()

    async def commands() -> None:
        if ground is None:
            await finished.wait()
            return
        getter = asyncio.ensure_future(ground.next_command())
        ended = asyncio.ensure_future(finished.wait())
        await asyncio.wait([getter, ended], return_when=asyncio.FIRST_COMPLETED)
        ended.cancel()
        if getter.done():
            state["done"] = True  # the control loop ends at its next step
            raise GroundCommand(getter.result())
        getter.cancel()

    async def link() -> None:
        while "done" not in state:
            silent = time.monotonic() - fc.cells.position_at
            if silent > cfg.link_timeout_s:
                raise FlightError(f"lost the flight controller: no telemetry for {silent:.1f} s")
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
            tg.create_task(control(), name="control")
            tg.create_task(watchdog(), name="watchdog")
            tg.create_task(link(), name="link")
            tg.create_task(commands(), name="ground-commands")
    except* FlightError as group:
        raise group.exceptions[0] from None
    except* GroundCommand as group:
        raise group.exceptions[0] from None
    finally:
        state["done"] = True
        gc.unfreeze()
        dog.join(timeout=1.0)
        if relearner is None:
            pool.shutdown(wait=False, cancel_futures=True)


def _report(ground: GroundLink, cmd: Command, p: Array, v: Array, k: int, relearned: bool,
            every: int) -> None:
    """The step's events, and telemetry every `every` steps."""
    if relearned:
        ground.event("relearn", t=cmd.t)
    if cmd.valid is False:
        ground.event("invalidation", t=cmd.t)
    if cmd.fallback:
        ground.event("fallback", t=cmd.t)
    if every and k % every == 0:
        ground.publish("telemetry", {
            "t_mission": cmd.t, "position_m": p, "velocity_m_s": v, "setpoint_m": cmd.r,
            "setpoint_velocity_m_s": cmd.r_v, "desired_m": cmd.p_d, "prediction_m": cmd.prediction,
            "deviation_m": cmd.d, "phase": cmd.phase})


class Watchdog(threading.Thread):
    """A thread, not a task: a control step that blocks the event loop (not just one that
    awaits forever) must still end in Hold. It reads the control task's last tick and, past
    the limit, commands Hold through MAVSDK's synchronous plugin, then wakes the loop."""

    def __init__(self, fc: FCLink, state: dict[str, float | bool], limit_s: float) -> None:
        super().__init__(name="watchdog", daemon=True)
        self.fc, self.state, self.limit_s = fc, state, limit_s
        self.fired: Future[object] = Future()
        self.message = ""
        self.held_at: float | None = None

    def run(self) -> None:
        while not self.state.get("done"):
            stalled = time.monotonic() - float(self.state["last_tick"])
            if stalled > self.limit_s:
                try:
                    self.fc.hold_from_thread()
                    self.held_at = time.monotonic()
                    self.message = f"control task stalled for {stalled:.2f} s: commanded Hold"
                except Exception as exc:  # the link may be gone as well
                    self.message = f"control task stalled for {stalled:.2f} s; Hold failed: {exc}"
                if not self.fired.done():  # the flight may have just ended
                    self.fired.set_result(None)
                return
            time.sleep(0.02)


def _result(path: Path, tracker: Tracker, periods: list[float], method: str,
            scale: float) -> FlightResult:
    from companion.flight.flightlog import read_log  # noqa: PLC0415 - small, only at the end

    _, cols = read_log(path)
    p = np.stack([cols["p_x"], cols["p_y"], cols["p_z"]], axis=1)
    t = cols["t"]
    traj = tracker.trajectory
    ok = np.isfinite(p).all(axis=1)
    dev = path_deviation(traj, p[ok])
    track = tracking_error(traj, t[ok], p[ok])
    nominal = tracker.dt / scale  # the wall-clock period
    jitter = np.abs(np.array(periods) - nominal) if periods else np.zeros(1)
    return FlightResult(path, 100 * float(dev.mean()), 100 * float(dev.max()),
                        100 * float(track.mean()), int(np.nansum(cols["relearn"])), int(ok.sum()),
                        1e3 * float(np.percentile(jitter, 99)), method,
                        1e3 * float(np.percentile(jitter, 50)))
