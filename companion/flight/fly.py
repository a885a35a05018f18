"""One flight: connect, take off, go to the start, fly the mission with the Tracker, end action.

Everything that can be checked is checked before arming (the mission, the model, the log
directory, the relearn worker). From arming on, every way the flight can end goes through the
Supervisor (companion/flight/supervisor.py): one commanded safe action, its reason published,
an exit code per kind. Every setpoint step, in the transfer as in the mission, first checks
that the companion still has the vehicle (Offboard, armed), that telemetry is alive and that
the vehicle is inside the deviation corridor about its path.

During the mission four tasks run under one TaskGroup, beside the telemetry streams: control,
watchdog, link and ground commands (companion/flight/mission_tasks.py, MissionRun). A task that
raises ends the flight as a failure, in Hold.

The flight's stages, each a named step handed the flight's parts (_Flight) whole: _take_off,
_in_offboard (_Offboard: the transfer, the settling, the mission), _end_action.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import time
from collections.abc import AsyncIterator, Awaitable, Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import numpy.typing as npt

from companion.config import Gains, load_tracker_config, method_for
from companion.flight.flightlog import FlightLog, log_name, mission_header
from companion.flight.link import FCLink, LinkError, TakenOver
from companion.flight.mission_tasks import FlightView, GroundCommand, MissionRun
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
from companion.tracker import Tracker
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
# after the mission: the last position setpoint held at zero velocity until the vehicle has been
# slower than this for BRAKED_S, at most BRAKE_MAX_S (simulated s), before the end action
BRAKED_M_S, BRAKED_S, BRAKE_MAX_S = 0.1, 0.3, 2.0


__all__ = ["FlightConfig", "FlightEnded", "FlightError", "FlightResult", "fly", "prepare"]


@dataclass(frozen=True)
class FlightConfig:
    url: str
    mission: Mission
    method: str = "best"  # a FlyMethod's name (none, paper, rule or best), checked by prepare
    model: Path | None = None  # the meta-trained artifact (default: the shipped one for fc)
    fc_profile: str = "px4"  # which tuned gains and look-ahead profile (px4 for a real PX4)
    # the estimate the vehicle flies on (companion.modes.fly_estimates): the gains tuned under
    # it (params/tuned-gains.yaml `best@vision`), else those tuned on the truth
    estimate: str = "ideal"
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
    method = method_for(tcfg, METHODS[method_name], cfg.fc_profile, estimate=cfg.estimate)
    tracker = Tracker(cfg.mission.trajectory(), method, tcfg,
                      model=model if method.uses_predictor else None)
    # load the compiled closest-point kernel now, not on the first control step
    tracker.trajectory.closest(tracker.trajectory.position(0.0), s_hint=0.0, window_m=1.0)
    return tracker, method_name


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
            return await _fly(_Flight(cfg, tracker, method_name, relearner, ground,
                                      ground.task if ground is not None else None, say))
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
                                flight: _Flight) -> FlightResult:
    """A ground command during take-off, the offboard start or the transfer: obeyed there (no
    flight log yet). abort ends as every abort does (Hold, exit 3). PX4 denies Land and Hold
    only to a disarmed vehicle: denied and not in the air, it never left the ground."""
    if command == "abort":
        raise await sup.end("ground-abort", "aborted by a ground command before the mission")
    cfg, method, stage = flight.cfg, flight.method, flight.stage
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


@dataclass(frozen=True)
class _Flight:
    """One flight's parts, from the connection to the end action: each stage is handed them
    whole. `ground_task` is the ground link's task as fly() found it (watched for its health)."""

    cfg: FlightConfig
    tracker: Tracker
    method: FlyMethod
    relearner: Relearner | None
    ground: GroundLink | None
    ground_task: asyncio.Task[None] | None
    say: Callable[[str], None]
    view: FlightView = field(default_factory=FlightView)  # what the ground's telemetry shows

    def stage(self, name: str, text: str) -> None:
        """A stage of the flight: said, its phase shown, published."""
        self.say(text)
        self.view.phase = _PHASES.get(name, self.view.phase)
        if self.ground is not None:
            self.ground.event("stage", stage=name, text=text)


async def _fly(flight: _Flight) -> FlightResult:
    cfg, ground, mission = flight.cfg, flight.ground, flight.cfg.mission
    async with FCLink(cfg.url, connect_timeout_s=30.0, clock_scale=cfg.time_scale) as fc, \
            _pilot_view(fc, ground, cfg, flight.view):
        sup = Supervisor(fc, ground, cfg.link_timeout_s)
        early = ground.take_command() if ground is not None else None
        if early is not None:  # accepted while connecting: refused here, before anything flies
            raise FlightError(f"ground command {early!r} before take-off: not taking off")
        await _check_fence(fc, cfg)
        flight.stage("connected", f"connected to {cfg.url}; arming and taking off to "
                     f"{mission.takeoff_altitude_m} m")
        ended = await _take_off(fc, sup, flight)
        if ended is not None:
            return ended
        flown = await _in_offboard(fc, sup, flight)
        if isinstance(flown, FlightResult):
            return flown
    result = _result(flown.log, flight.tracker, flown.periods, flight.method, cfg.time_scale)
    return replace(result, ended_by=flown.ended_by, cpu_share=flown.cpu_share,
                   mqtt_dropped=ground.dropped if ground is not None else 0,
                   relearn_workers_lost=(flight.relearner.lost if flight.relearner is not None
                                         else 0))


async def _take_off(fc: FCLink, sup: Supervisor, flight: _Flight) -> FlightResult | None:
    """Arm, take off and start Offboard; a ground command meanwhile ends the flight there (its
    result). None: in Offboard at the take-off point."""
    cfg, ground = flight.cfg, flight.ground
    try:  # a ground command ends take-off and the offboard start at once
        await _obeying(ground, fc.arm_and_take_off(cfg.mission.takeoff_altitude_m))
        await _obeying(ground, fc.start_offboard(
            fc.cells.position.copy(), np.zeros(3),  # 0.5 s simulated
            period_s=flight.tracker.dt / cfg.time_scale, lead_s=0.5 / cfg.time_scale))
    except GroundCommand as cmd:
        return await _ended_before_mission(fc, sup, str(cmd), flight)
    except asyncio.CancelledError:
        if not fc.armed_by_us:
            raise
        raise sup.signalled() from None
    except TakenOver as exc:  # the autopilot's failsafe, a pilot: theirs now, not fought
        raise await sup.end("outside-control", str(exc)) from None
    except Exception as exc:
        if not fc.armed_by_us:  # nothing flew: refused, as a bad model is
            raise FlightError(f"refusing to take off: {exc}") from None
        raise await sup.end("takeoff", f"take-off failed: {exc}") from None
    return None


async def _in_offboard(fc: FCLink, sup: Supervisor, flight: _Flight) -> FlightResult | _Flown:
    """From Offboard on: the transfer, the settling, the mission and the end action, every
    ending early through the supervisor. A FlightResult when a ground command ended it before
    the mission; what was flown when the end action is done."""
    try:
        try:
            flown = await _Offboard(fc, flight).run()
        except GroundCommand as cmd:  # during the transfer or the settling
            return await _ended_before_mission(fc, sup, str(cmd), flight)
        await _end_action(fc, flight, flown)
    except asyncio.CancelledError:  # SIGTERM or Ctrl-C: never leave the FC on a stale setpoint
        raise sup.signalled() from None
    except Breach as b:
        raise await sup.end(b.kind, b.reason, b.commanded) from None
    except Exception as exc:  # anything else: the companion failed
        raise await sup.end("failure", f"{type(exc).__name__}: {exc}") from None
    flight.stage("ended", f"{flown.end_action} complete")
    if flight.ground is not None:  # as every other ending is (supervisor.py)
        flight.ground.event("ended", kind="completed", reason=f"{flown.ended_by}: "
                            f"{flown.end_action} complete", exit_code=0)
    return flown


async def _end_action(fc: FCLink, flight: _Flight, flown: _Flown) -> None:
    """The mission's end action (or the ground command's): land, return or hold."""
    end_action = flown.end_action
    flight.stage("end", f"mission done ({flown.ended_by}); end action {end_action}")
    flight.view.phase, flight.view.command = _END_PHASES.get(end_action, end_action), None
    try:
        if end_action == "land":
            await fc.land()
        elif end_action == "return":
            await fc.return_to_launch()
        else:
            await fc.hold()
    except Exception as exc:
        raise Breach("failure", f"the end action {end_action} failed: {exc}") from None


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


class _Offboard:
    """In Offboard: the transfer to the start, the settling, the mission. Breach or
    GroundCommand("abort") end it early."""

    def __init__(self, fc: FCLink, flight: _Flight) -> None:
        cfg, tracker = flight.cfg, flight.tracker
        self.fc, self.flight = fc, flight
        self.dt, self.scale = tracker.dt, cfg.time_scale
        corridor = cfg.corridor_m if cfg.corridor_m is not None else tracker.cfg.flight.corridor_m
        self.guard = _Guard(fc, corridor, cfg.link_timeout_s)

    async def run(self) -> _Flown:
        fc, ground, view = self.fc, self.flight.ground, self.flight.view
        here, start = fc.cells.position.copy(), self.flight.tracker.trajectory.position(0.0)
        distance = float(np.linalg.norm(start - here))
        if distance > 0.05:
            self.flight.stage("offboard", f"offboard; transfer {distance:.1f} m to the mission "
                              "start")
            view.phase = "transfer"
            await _obeying(ground, self.transfer(here, start))
        view.phase = "settle"
        await _obeying(ground, self.settle(start))
        flown = await self.mission()
        await self.brake()
        return flown

    async def stream(self, duration_s: float, setpoint: Callable[[float], tuple[Array, Array]],
                     guard: Callable[[], None], until: Callable[[], bool] = lambda: False) -> None:
        """Send setpoint(t) every dt (simulated) for duration_s, or until `until()` holds, on a
        monotonic deadline; `guard()` first at every step (it raises Breach)."""
        fc, dt, scale = self.fc, self.dt, self.scale
        start = time.monotonic()
        k = 0
        while k * dt <= duration_s and not until():
            guard()
            r, r_v = setpoint(k * dt)
            await fc.send(r, r_v)
            k += 1
            await asyncio.sleep(max(0.0, start + k * dt / scale - time.monotonic()))

    async def transfer(self, here: Array, start: Array) -> None:
        """To the mission's start at TRANSFER_SPEED_M_S, uncorrected, in the leg's corridor."""
        fc = self.fc
        leg = through(np.array([here, start]), speeds=TRANSFER_SPEED_M_S)
        await self.stream(leg.duration, lambda t: (leg.position(t), leg.sample(t)[1]),
                          lambda: self.guard(off_segment(fc.cells.position, here, start)))

    async def settle(self, start: Array) -> None:
        """Hold the start until the vehicle is still there for half a second (at most
        SETTLE_MAX_S): the mission's first second then begins from rest, as it was planned."""
        await self.hold_still(start, SETTLE_MAX_S, speed_m_s=SETTLED_M_S, for_s=0.5,
                              within_m=SETTLED_M)

    async def brake(self) -> None:
        """The last position setpoint held at zero velocity until the vehicle is slow, before
        the end action. PX4's Land and Hold start from the setpoint they take over: the look-
        ahead's correction moves up to its rate limit a step, and fed forward that is a velocity
        setpoint of up to 1 m/s; on PX4 SIH, Land commanded after one of 1 m/s upwards climbed
        1-3 m before it descended (2 of 6 flights, 2026-12-18; docs/px4.md)."""
        await self.hold_still(self.fc.last_setpoint.copy(), BRAKE_MAX_S, speed_m_s=BRAKED_M_S,
                              for_s=BRAKED_S + self.dt / 2)  # more than BRAKED_S: one step past

    async def hold_still(self, r: Array, max_s: float, *, speed_m_s: float, for_s: float,
                         within_m: float | None = None) -> None:
        """Stream the position r at zero velocity until the vehicle has been slower than
        speed_m_s (and, with within_m, that near r) for for_s, at most max_s (simulated s)."""
        fc, dt = self.fc, self.dt
        still_s = 0.0

        def still() -> bool:
            nonlocal still_s
            ok = bool(np.linalg.norm(fc.cells.velocity) < speed_m_s)
            if within_m is not None:
                ok = ok and bool(np.linalg.norm(fc.cells.position - r) < within_m)
            still_s = still_s + dt if ok else 0.0
            return still_s >= for_s

        await self.stream(max_s, lambda _t: (r, np.zeros(3)),
                          lambda: self.guard(off_segment(fc.cells.position, r, r)), until=still)

    async def mission(self) -> _Flown:
        """The mission under the Tracker, logged; a ground land or hold ends it early, as
        its end action."""
        fc, flight = self.fc, self.flight
        cfg, mission, method = flight.cfg, flight.cfg.mission, flight.method
        traj = flight.tracker.trajectory
        flight.stage("mission", f"flying {mission.name} ({traj.duration:.1f} s) with method "
                     f"{method}")
        flightlog = self.flight_log()
        run = MissionRun(fc=fc, tracker=flight.tracker, flightlog=flightlog,
                         relearner=flight.relearner, ground=flight.ground,
                         ground_task=flight.ground_task, guard=self.guard, view=flight.view,
                         duration_s=traj.duration + SETTLE_S, time_scale=cfg.time_scale,
                         watchdog_s=cfg.watchdog_s, link_timeout_s=cfg.link_timeout_s)
        end_action: str = mission.end_action
        ended_by = "mission"
        cpu0, wall0 = time.process_time(), time.monotonic()
        try:
            try:
                await run.run()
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
            raise Breach("failure", f"the flight log {flightlog.path} failed: {exc}") from None
        # the whole process's CPU (MAVSDK's threads included, the relearn process not)
        cpu_share = (time.process_time() - cpu0) / max(time.monotonic() - wall0, 1e-9)
        return _Flown(flightlog, run.periods, end_action, ended_by, cpu_share)

    def flight_log(self) -> FlightLog:
        """The mission's log, opened, with its header."""
        fc, cfg, method = self.fc, self.flight.cfg, self.flight.method
        mission = cfg.mission
        path = cfg.log_dir / log_name(cfg.vehicle, mission.name, method, cfg.fault)
        return FlightLog(path, {"vehicle": cfg.vehicle, "mission": mission.name,
                                "method": method, "fault": cfg.fault,
                                "fc_profile": cfg.fc_profile, "rate_hz": f"{1 / self.dt:g}",
                                "estimate": cfg.estimate, "gains": _gains_text(
                                    self.flight.tracker.method.gains),
                                "time_scale": f"{cfg.time_scale:g}",
                                # positions in the log are NED from home; home in the
                                # autopilot's local frame, m (its origin is the first fix)
                                "frame": "NED from home",
                                "home_local_ned_m": " ".join(f"{x:.3f}" for x in fc.home),
                                **mission_header(mission, fc.clock.now(time.monotonic())),
                                **dict(cfg.log_meta)})


def _gains_text(g: Gains) -> str:
    return f"kp {g.kp:g} ki {g.ki:g} kd {g.kd:g}"


# stage events -> the phase telemetry names until the next one (take-off's two come from the
# link: arming, takeoff); the end action's phase is set where it is commanded
_PHASES = {"connected": "preflight", "offboard": "offboard", "mission": "mission",
           "end": "end", "ended": "ended"}
_END_PHASES = {"land": "landing", "return": "return", "hold": "hold"}


@contextlib.asynccontextmanager
async def _pilot_view(fc: FCLink, ground: GroundLink | None, cfg: FlightConfig,
                      now: FlightView) -> AsyncIterator[None]:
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


def telemetry(fc: FCLink, now: FlightView) -> dict[str, Any]:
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
