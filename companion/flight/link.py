"""The link to the flight controller over MAVSDK 4.x (`mavsdk.asyncio`), as an async context.

Any PX4-compatible autopilot: a real one on the companion computer's serial or UDP link, or
the bundled SITL. Telemetry arrives through one subscription task per stream into latest-value
cells (MAVSDK queues every sample unboundedly; the cells keep only the newest, stamped with the
monotonic clock). Requests go through a dedicated executor, so that a slow parameter or
command call never queues behind (or in front of) a setpoint.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import math
import time
import weakref
from collections import deque
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from types import TracebackType
from typing import Any

import numpy as np
import numpy.typing as npt
from mavsdk import log_subscribe
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.mavlink_direct import MavlinkDirectAsync
from mavsdk.asyncio.plugins.offboard import OffboardAsync, PositionNedYaw, VelocityNedYaw
from mavsdk.asyncio.plugins.param import ParamAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

from companion.flight.clock import AutopilotClock

Array = npt.NDArray[np.float64]
log = logging.getLogger("companion.link")
ARMED_CHECK_S = 3.0  # wall s: three HEARTBEATs, for the armed flag after an unanswered arm
DISARM_SURE_S = 10.0  # wall s a disarm is asked for after an unanswered arm not seen armed
_JSON_MAX = 4096  # bytes: a MAVLink message's fields as JSON are far smaller; more is not one
# STATUSTEXT severities that explain a refusal or a failsafe (MAVSDK's StatusTextType names)
_SEVERE = frozenset({"EMERGENCY", "ALERT", "CRITICAL", "ERROR", "WARNING"})
# the telemetry subscriptions, each a `_telemetry_NAME` method of FCLink
_TELEMETRY_STREAMS = ("position", "armed", "in_air", "mode", "landed", "health", "details",
                      "global_position", "battery", "status_text")
REASON_WAIT_S = 0.5  # wall s a refusal waits for the STATUSTEXT that explains it
HEARTBEAT_WAIT_S = 2.5  # wall s: mode and arming arrive with the 1 Hz HEARTBEAT
UNARMABLE_MODES = frozenset({"OFFBOARD", "LAND", "RETURN_TO_LAUNCH"})  # PX4 refuses to arm there
# MAVSDK's names of the modes a take-off passes through: PX4 climbs in Takeoff and holds on
# arrival. Any other mode, or a disarm, is the autopilot's failsafe, a pilot or a ground station
TAKEOFF_MODES = frozenset({"TAKEOFF", "HOLD"})
# HEARTBEATs in a row that must show the take-off taken over: the armed flag and the mode come
# from HEARTBEAT in two streams, and the first one after the request may be from before it
TAKEN_OVER_BEATS = 2
# wall s of setpoints at rest (here, zero velocity) before Hold or Land is commanded from
# Offboard: PX4's Hold and Land take over from the last setpoint, its velocity and the
# acceleration the controller made of it, and stop from there jerk-limited. After best's
# correction fed forward (a velocity setpoint of 1 m/s up, flipping step to step) PX4 SIH's Hold
# climbed 2.7 m on Ctrl-C (2026-12-18, docs/px4.md); MAVSDK re-sends the stored setpoint at
# 20 Hz, so 0.3 s is six of them, as the brake before a mission's end action holds (BRAKED_S)
REST_S = 0.3
FRESH_S = 0.5  # wall s: telemetry older than this is a lost link's, not where the vehicle is


class LinkError(RuntimeError):
    """The flight controller could not be reached, refused a request, or went silent.
    `unanswered`: no answer came (the link may be gone), rather than a refusal."""

    def __init__(self, message: str, unanswered: bool = False) -> None:
        super().__init__(message)
        self.unanswered = unanswered


class TakenOver(LinkError):  # noqa: N818 - an event, as FlightEnded
    """Someone else took the vehicle during the take-off (PX4's failsafe: a blind land when its
    sensors failed, measured on PX4 SIH; a pilot; a ground station): what they did, in words."""


@dataclass
class Cells:
    """The newest value of each telemetry stream and when it arrived (time.monotonic, s)."""

    position: Array = field(default_factory=lambda: np.full(3, np.nan))  # m, NED from home
    local: Array = field(default_factory=lambda: np.full(3, np.nan))  # m, the autopilot's local NED
    velocity: Array = field(default_factory=lambda: np.full(3, np.nan))  # m/s, NED
    position_at: float = -math.inf
    armed: bool = False
    in_air: bool = False
    flight_mode: str = "UNKNOWN"  # from HEARTBEAT: 1 Hz
    heartbeat_at: float = -math.inf  # when the newest HEARTBEAT's mode arrived
    landed_state: str = "UNKNOWN"  # from EXTENDED_SYS_STATE: faster (PX4 onboard: 5 Hz)
    healthy: bool = False
    samples: int = 0  # position-velocity samples received
    position_valid_s: float | None = None  # autopilot time (s) the newest position was valid at
    # for the ground (telemetry in every phase), not for control: NaN until first received
    latitude_deg: float = math.nan  # WGS84, from GLOBAL_POSITION_INT
    longitude_deg: float = math.nan
    altitude_amsl_m: float = math.nan  # above mean sea level
    altitude_relative_m: float = math.nan  # above home
    battery_v: float = math.nan
    battery_remaining_pct: float = math.nan  # 0-100
    armable: bool = False  # MAVSDK's is_armable (the autopilot's pre-arm check)
    # STATUSTEXT, newest last: (time.monotonic s, MAVSDK severity name, text)
    status_texts: deque[tuple[float, str, str]] = field(default_factory=lambda: deque(maxlen=32))


def _mavsdk_log(level: Any, message: str, file: str, line: int) -> bool:
    log.debug("mavsdk: %s", message)
    return True  # swallowed: MAVSDK prints to stdout in colour otherwise


_EXECUTORS: weakref.WeakKeyDictionary[asyncio.AbstractEventLoop, ThreadPoolExecutor] = (
    weakref.WeakKeyDictionary())


def _own_default_executor(loop: asyncio.AbstractEventLoop) -> None:
    """MAVSDK runs every request in the loop's default executor (min(32, CPUs + 4) threads: 6
    here); slow calls (parameter timeouts, arming) could hold them all while a setpoint waits.
    One larger pool per loop, set once; asyncio.run shuts it down at the end."""
    if loop not in _EXECUTORS:
        _EXECUTORS[loop] = ThreadPoolExecutor(max_workers=16, thread_name_prefix="fc-link")
        loop.set_default_executor(_EXECUTORS[loop])


class FCLink:
    """`async with FCLink(url) as fc:` connects (or raises LinkError) and streams telemetry."""

    def __init__(self, url: str, *, connect_timeout_s: float = 30.0,
                 telemetry_rate_hz: float = 100.0, clock_scale: float = 1.0) -> None:
        # 100 Hz position telemetry: at 50 Hz the newest sample is up to 20 ms old at a step,
        # 2-3 cm along the path at slalom speeds, and the flights came out 1.6x the batch runs
        self.url = url
        self.connect_timeout_s = connect_timeout_s
        self.telemetry_rate_hz = telemetry_rate_hz
        self.cells = Cells()
        self.clock = AutopilotClock(clock_scale)  # autopilot s per local s: the SITL's speed
        self.direct: MavlinkDirectAsync | None = None
        self._tasks: list[asyncio.Task[None]] = []
        self._mavsdk: Mavsdk | None = None
        self.telemetry: TelemetryAsync | None = None
        self.action: ActionAsync | None = None
        self.offboard: OffboardAsync | None = None
        self.param: ParamAsync | None = None
        self.armed_by_us = False  # the arm request was accepted: from here a failure must land
        self.on_status_text: Any = None  # (severity, text) -> None, for each STATUSTEXT
        self.activity = "connecting"  # what the link is doing for the flight, for the ground
        self.last_setpoint: Array = np.full(3, np.nan)  # m, NED: the newest position sent
        # Where the mission frame's origin lies in the autopilot's local NED frame, m: the
        # vehicle's position at rest before arming (home, as PX4 sets it at arming). PX4's local
        # origin is where EKF2 first had a GNSS fix, so the ground is anywhere near z = 0
        # (about -0.8..+0.8 m measured on PX4 SIH): missions fly relative to home, never at
        # absolute local z. Telemetry in `cells.position` is relative to it, setpoints added to it.
        self.home = np.zeros(3)
        self._released = False  # offboard given up to someone else: nothing is sent any more
        self.streamed = False  # a setpoint has been handed to MAVSDK's offboard stream

    async def __aenter__(self) -> FCLink:
        _own_default_executor(asyncio.get_running_loop())
        log_subscribe(_mavsdk_log)
        cfg = Configuration.create_with_component_type(ComponentType.COMPANION_COMPUTER)
        self._mavsdk = Mavsdk(cfg)
        await self._mavsdk.__aenter__()
        try:
            await self._mavsdk.add_any_connection(self.url)
            system = await self._mavsdk.first_autopilot(timeout_s=self.connect_timeout_s)
        except Exception as exc:
            await self._close_mavsdk()
            raise LinkError(f"cannot open {self.url}: {exc}") from None
        if system is None:
            await self._close_mavsdk()
            raise LinkError(f"no autopilot heartbeat on {self.url} within "
                            f"{self.connect_timeout_s:.0f} s")
        self.telemetry, self.action = TelemetryAsync(system), ActionAsync(system)
        self.offboard = OffboardAsync(system)
        self.direct = MavlinkDirectAsync(system)
        self.param = ParamAsync(system)
        self._start_streams()
        with contextlib.suppress(Exception):  # an autopilot may refuse: its default rate serves
            await self.telemetry.set_rate_position_velocity_ned(self.telemetry_rate_hz)
        return self

    def _tel(self) -> TelemetryAsync:
        assert self.telemetry is not None, "connect() first"
        return self.telemetry

    def _start_streams(self) -> None:
        """One task per telemetry subscription, each keeping its cells current."""
        streams = {name: getattr(self, f"_telemetry_{name}") for name in _TELEMETRY_STREAMS}
        self._tasks = [asyncio.create_task(f(), name=f"telemetry-{name}")
                       for name, f in streams.items()]
        self._tasks += [asyncio.create_task(self._stamps(name), name=f"stamps-{name}")
                        for name in ("LOCAL_POSITION_NED", "SYSTEM_TIME", "TIMESYNC")]

    async def _telemetry_position(self) -> None:
        tel, c = self._tel(), self.cells
        async for pv in tel.subscribe_position_velocity_ned():
            p, v = pv.position, pv.velocity
            c.local = np.array([p.north_m, p.east_m, p.down_m])
            c.position = c.local - self.home
            c.velocity = np.array([v.north_m_s, v.east_m_s, v.down_m_s])
            c.position_at = time.monotonic()
            c.samples += 1

    async def _telemetry_armed(self) -> None:
        tel, c = self._tel(), self.cells
        async for a in tel.subscribe_armed():
            c.armed = bool(a)

    async def _telemetry_in_air(self) -> None:
        tel, c = self._tel(), self.cells
        async for a in tel.subscribe_in_air():
            c.in_air = bool(a)

    async def _telemetry_mode(self) -> None:
        tel, c = self._tel(), self.cells
        async for m in tel.subscribe_flight_mode():
            c.flight_mode = getattr(m, "name", str(m))
            c.heartbeat_at = time.monotonic()  # MAVSDK: one sample per HEARTBEAT

    async def _telemetry_landed(self) -> None:
        tel, c = self._tel(), self.cells
        async for s in tel.subscribe_landed_state():
            c.landed_state = getattr(s, "name", str(s))

    async def _telemetry_health(self) -> None:
        tel, c = self._tel(), self.cells
        async for h in tel.subscribe_health_all_ok():
            c.healthy = bool(h)

    async def _telemetry_details(self) -> None:
        tel, c = self._tel(), self.cells
        async for h in tel.subscribe_health():
            c.armable = bool(h.is_armable)

    async def _telemetry_global_position(self) -> None:
        tel, c = self._tel(), self.cells
        async for g in tel.subscribe_position():
            c.latitude_deg, c.longitude_deg = float(g.latitude_deg), float(g.longitude_deg)
            c.altitude_amsl_m = float(g.absolute_altitude_m)
            c.altitude_relative_m = float(g.relative_altitude_m)

    async def _telemetry_battery(self) -> None:
        tel, c = self._tel(), self.cells
        async for b in tel.subscribe_battery():
            c.battery_v, c.battery_remaining_pct = float(b.voltage_v), float(b.remaining_percent)

    async def _telemetry_status_text(self) -> None:
        tel, c = self._tel(), self.cells
        async for st in tel.subscribe_status_text():
            severity = getattr(st.type, "name", str(st.type))
            c.status_texts.append((time.monotonic(), severity, str(st.text)))
            log.log(logging.WARNING if severity in _SEVERE else logging.INFO,
                    "autopilot %s: %s", severity.lower(), st.text)
            if self.on_status_text is not None:
                self.on_status_text(severity, str(st.text))

    async def _stamps(self, name: str) -> None:
        """The autopilot's time stamps: when the newest position was valid (LOCAL_POSITION_NED's
        time_boot_ms), and its clock (SYSTEM_TIME, or a TIMESYNC request it sends: ts1 is its
        time now) for the sample's age. A malformed message is skipped, never trusted."""
        assert self.direct is not None
        async for msg in self.direct.subscribe_message(name):
            at = time.monotonic()
            text = msg.fields_json
            if not isinstance(text, str) or len(text) > _JSON_MAX:
                continue
            try:
                fields = json.loads(text)
                if name == "LOCAL_POSITION_NED":
                    self.cells.position_valid_s = float(fields["time_boot_ms"]) / 1e3
                elif name == "SYSTEM_TIME":
                    self.clock.stamp(float(fields["time_boot_ms"]) / 1e3, at)
                elif int(fields["tc1"]) == 0 and int(msg.component_id) == 1:
                    # the autopilot's own request: ts1 is its time now, ns
                    self.clock.stamp(float(fields["ts1"]) / 1e9, at)
            except (ValueError, KeyError, TypeError):
                continue

    def sample_age_s(self) -> float:
        """How old (autopilot seconds) the newest position sample is now; 0 where unknown."""
        return self.clock.age(self.cells.position_valid_s, time.monotonic())

    async def __aexit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                        tb: TracebackType | None) -> None:
        for t in self._tasks:
            t.cancel()
        await asyncio.gather(*self._tasks, return_exceptions=True)
        for plugin in (self.offboard, self.action, self.telemetry, self.direct):  # offboard first
            if plugin is not None:
                with contextlib.suppress(Exception):
                    plugin.destroy()
        await self._close_mavsdk()

    async def _close_mavsdk(self) -> None:
        if self._mavsdk is not None:
            with contextlib.suppress(Exception):
                await self._mavsdk.__aexit__(None, None, None)
            self._mavsdk = None

    # ------------------------------------------------------------------ requests
    async def _request(self, what: str, call: Any, timeout_s: float = 10.0) -> Any:
        asked = time.monotonic()
        try:
            return await asyncio.wait_for(call, timeout_s)
        except TimeoutError:
            raise LinkError(f"{what}: no answer within {timeout_s:g} s", unanswered=True) from None
        except Exception as exc:  # MAVSDK raises <Plugin>Error with .result
            result = getattr(exc, "result", None)
            name = getattr(result, "name", result)
            unanswered = name in ("TIMEOUT", "NO_SYSTEM", "CONNECTION_ERROR")
            why = "" if unanswered else await self._reason_since(asked)
            raise LinkError(f"{what} refused: {name or exc}{why}", unanswered=unanswered) from None

    async def _reason_since(self, since: float, wait_s: float = REASON_WAIT_S) -> str:
        """The autopilot's STATUSTEXT explaining a refusal (PX4 sends it before the ack; MAVSDK
        may hand it over a moment after the result), as " (autopilot: ...)", or ""."""
        deadline = time.monotonic() + wait_s
        while True:
            texts = self.reasons(since)
            if texts or time.monotonic() > deadline:
                return f" (autopilot: {texts})" if texts else ""
            await asyncio.sleep(0.02)

    def reasons(self, since: float) -> str:
        """The warnings and worse the autopilot sent since `since` (time.monotonic s), joined."""
        seen = [text for at, severity, text in self.cells.status_texts
                if at >= since and severity in _SEVERE]
        return "; ".join(dict.fromkeys(seen))  # in order, each once

    async def geofence(self) -> tuple[float, float]:
        """The autopilot's own fence (m): GF_MAX_HOR_DIST and GF_MAX_VER_DIST, 0 disabled."""
        assert self.param is not None
        p = self.param
        # 3 s each: on a lossy link the flight goes on with the defaults rather than wait
        horizontal = await self._request("GF_MAX_HOR_DIST", p.get_param_float("GF_MAX_HOR_DIST"), 3.0)
        vertical = await self._request("GF_MAX_VER_DIST", p.get_param_float("GF_MAX_VER_DIST"), 3.0)
        return float(horizontal), float(vertical)

    async def wait_until(self, what: str, predicate: Any, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while not predicate():
            if time.monotonic() > deadline:
                raise LinkError(f"timed out after {timeout_s:.0f} s waiting for {what}")
            await asyncio.sleep(0.02)

    async def arm_and_take_off(self, altitude_m: float, timeout_s: float = 60.0) -> None:
        assert self.action is not None
        self.activity = "preflight"
        await self.wait_until("a healthy autopilot (health_all_ok)", lambda: self.cells.healthy,
                              timeout_s)
        await self.wait_until("position telemetry", lambda: self.cells.samples > 0, timeout_s)
        await self.leave_unarmable_mode()
        await self.set_home_at_rest()
        await self._request("set takeoff altitude", self.action.set_takeoff_altitude(altitude_m))
        self.activity = "arming"
        try:
            await self._request("arm", self.action.arm())
        except LinkError as exc:
            # No answer is not a refusal: the command may have armed the vehicle and only its
            # COMMAND_ACK been lost (measured on a link losing 60 % of its datagrams). The
            # HEARTBEAT's armed flag (1 Hz) decides; armed, the failure ends in a Land.
            if exc.unanswered:
                with contextlib.suppress(LinkError):
                    await self.wait_until("armed", lambda: self.cells.armed, ARMED_CHECK_S)
                self.armed_by_us = self.cells.armed
                if not self.armed_by_us:  # the HEARTBEATs may have been lost too (CI, 60 %)
                    sure = await self._disarm_to_make_sure()
                    raise LinkError(f"{exc}; {sure}", unanswered=True) from None
            raise
        self.armed_by_us = True
        self.activity = "takeoff"
        await self._request("takeoff", self.action.takeoff())
        still_ours = self._take_off_watch()
        await self.wait_until(f"the take-off to {altitude_m:.1f} m above home",
                              lambda: still_ours()
                              and abs(-self.cells.position[2] - altitude_m) < 0.15,
                              timeout_s)

    def _take_off_watch(self) -> Callable[[], bool]:
        """A check for the take-off's wait, from the request's answer on: True while the newest
        HEARTBEAT since then (the second on: the first may be older than the switch it answers)
        shows the vehicle armed in a take-off's mode (none yet: False, so that an altitude
        reached under someone else's Land never starts Offboard over it, as it did in our SITL);
        raises TakenOver once TAKEN_OVER_BEATS in a row show it disarmed or in another mode.
        Before this, a failsafe Land during the climb (PX4 SIH lost its baro and compass on a
        fresh boot: "Failsafe: blind land", then "Disarmed by landing" 5 s later) left the
        companion waiting out its 60 s for an altitude that never came."""
        c = self.cells
        judged_at = time.monotonic()  # HEARTBEATs that arrived after the request's answer
        skip = 1  # the first of them may have been sent before the request (or a pilot's) took
        in_a_row = 0
        shown: list[str] = []  # what those HEARTBEATs showed, each once, in order
        ours = False

        def check() -> bool:
            nonlocal judged_at, skip, in_a_row, ours
            if c.heartbeat_at <= judged_at:
                return ours
            judged_at = c.heartbeat_at
            if skip:
                skip -= 1
                return False
            what = ("disarmed" if not c.armed else
                    f"mode {c.flight_mode}" if c.flight_mode not in TAKEOFF_MODES else None)
            ours = what is None
            if what is None:
                in_a_row = 0
                shown.clear()
                return True
            in_a_row += 1
            if what not in shown:
                shown.append(what)
            if in_a_row >= TAKEN_OVER_BEATS:  # e.g. "mode LAND, then disarmed"
                raise TakenOver(f"outside control during the take-off: {', then '.join(shown)}")
            return False
        return check

    async def _disarm_to_make_sure(self) -> str:
        """After an unanswered arm that no HEARTBEAT showed armed: the vehicle is on the ground,
        armed or not, and a disarm is safe either way (PX4 accepts it when already disarmed).
        Asked until one is answered or DISARM_SURE_S pass; what happened, in words."""
        assert self.action is not None
        deadline = time.monotonic() + DISARM_SURE_S
        while time.monotonic() < deadline:
            try:
                await self._request("disarm", self.action.disarm(), 3.0)
            except LinkError as exc:
                if not exc.unanswered:
                    return f"a disarm to make sure was refused ({exc})"
                continue
            return "disarmed to make sure (the autopilot confirmed)"
        log.warning("no answer to a disarm within %.0f s after an unanswered arm", DISARM_SURE_S)
        return (f"a disarm to make sure went unanswered for {DISARM_SURE_S:.0f} s (PX4 disarms "
                f"by itself after COM_DISARM_PRFLT)")

    async def set_home_at_rest(self, duration_s: float = 0.5) -> None:
        """The mission frame's origin: the mean local position over `duration_s` (wall) at rest,
        before arming (one sample would carry the estimate's white noise into the whole
        flight). Refused in the air: a vehicle flying already has no ground to measure."""
        if self.cells.in_air:
            raise LinkError("the vehicle is in the air already: the companion arms and takes off "
                            "itself, from the ground")
        seen, samples = self.cells.samples, list[Array]()
        deadline = time.monotonic() + duration_s
        while time.monotonic() < deadline or not samples:
            if self.cells.samples != seen:
                seen = self.cells.samples
                samples.append(self.cells.local.copy())
            await asyncio.sleep(0.005)
            if time.monotonic() > deadline + 5.0:
                raise LinkError("no position telemetry at rest to set home from")
        home = np.mean(samples, axis=0)
        if not np.all(np.isfinite(home)):
            raise LinkError(f"the position at rest is not finite ({home}): no home")
        self.home = home
        self.cells.position = self.cells.local - home
        log.info("home (the mission frame's origin) at local NED %s m", np.round(home, 3))

    async def start_offboard(self, r: Array, r_v: Array, period_s: float, lead_s: float = 0.5,
                             attempts: int = 3, confirm_s: float = 3.0) -> None:
        """Setpoints streamed first (PX4 enters Offboard only under a live stream; MAVSDK needs
        one before start()), then offboard.start(), confirmed by the mode in HEARTBEAT (1 Hz).
        A denied or unconfirmed start is retried, the stream going on, `attempts` times; then
        LinkError. period_s and lead_s are wall seconds."""
        assert self.offboard is not None
        self.activity = "offboard_start"
        await self._hold_stream(r, r_v, period_s, lead_s)
        why = ""
        for attempt in range(1, attempts + 1):
            try:
                await self._request("offboard start", self.offboard.start(), timeout_s=5.0)
                await self._hold_stream(r, r_v, period_s, confirm_s,
                                        until=lambda: self.cells.flight_mode == "OFFBOARD")
                if self.cells.flight_mode == "OFFBOARD":
                    return
                why = f"the mode stayed {self.cells.flight_mode} for {confirm_s:.0f} s"
            except LinkError as exc:
                why = str(exc)
            log.warning("offboard start, attempt %d of %d: %s", attempt, attempts, why)
            await self._hold_stream(r, r_v, period_s, lead_s)
        raise LinkError(f"offboard start failed {attempts} times (last: {why})")

    async def _hold_stream(self, r: Array, r_v: Array, period_s: float, duration_s: float,
                           until: Any = lambda: False) -> None:
        deadline = time.monotonic() + duration_s
        while time.monotonic() < deadline and not until():
            await self.send(r, r_v)
            await asyncio.sleep(period_s)

    async def send(self, r: Array, r_v: Array, yaw_deg: float = 0.0) -> None:
        """The position+velocity setpoint, handed to MAVSDK in line: the setter only stores the
        target for MAVSDK's own sender (about 0.1 ms), while the asyncio wrapper's executor
        round trip added milliseconds of scheduling jitter to the setpoint period."""
        self._store(r, r_v, yaw_deg)

    def _store(self, r: Array, r_v: Array, yaw_deg: float = 0.0) -> None:
        """The setpoint MAVSDK streams from now on (mission frame, m and m/s, NED); callable
        from a thread as well (MAVSDK's synchronous plugin)."""
        if self._released:
            return
        assert self.offboard is not None
        self.streamed = True
        self.last_setpoint = r
        r = r + self.home  # the mission frame to the autopilot's local frame
        self.offboard._plugin.set_position_velocity_ned(
            PositionNedYaw(float(r[0]), float(r[1]), float(r[2]), yaw_deg),
            VelocityNedYaw(float(r_v[0]), float(r_v[1]), float(r_v[2]), yaw_deg))

    def _store_rest(self) -> bool:
        """Stream the vehicle's position at zero velocity (the last setpoint's position where
        telemetry is stale or has none: a lost link), if offboard setpoints are being streamed;
        whether it did."""
        if self._released or not self.streamed or self.offboard is None:
            return False
        here = self.cells.position
        fresh = time.monotonic() - self.cells.position_at < FRESH_S
        r = here if fresh and np.isfinite(here).all() else self.last_setpoint
        if not np.isfinite(r).all():
            return False
        self._store(np.array(r, dtype=float), np.zeros(3))
        return True

    async def come_to_rest(self) -> None:
        """Before Hold or Land from Offboard: REST_S of setpoints at rest, so that the mode
        takes over from a setpoint at rest, not from the last one's velocity (REST_S)."""
        if self._store_rest():
            await asyncio.sleep(REST_S)

    async def hold(self, request_timeout_s: float = 10.0) -> None:
        """Leave offboard for Hold (MAVSDK: stop the stream, then DO_SET_MODE Hold)."""
        assert self.offboard is not None
        await self._request("offboard stop (hold)", self.offboard.stop(), request_timeout_s)

    async def leave_unarmable_mode(self) -> None:
        """On the ground, disarmed, in a mode PX4 will not arm in (Offboard without a stream,
        Land, Return: left so by an earlier flight that ended on the ground), switch to Hold,
        which PX4 allows any disarmed vehicle, so that arming is not refused for it."""
        assert self.action is not None
        await self.wait_until("a HEARTBEAT", lambda: self.cells.flight_mode != "UNKNOWN",
                              HEARTBEAT_WAIT_S)
        c = self.cells
        if not c.armed and c.flight_mode in UNARMABLE_MODES:
            log.warning("disarmed in %s: switching to Hold to arm", c.flight_mode)
            await self._request(f"Hold (from {c.flight_mode}, disarmed)", self.action.hold())
            await self.wait_until(f"Hold instead of {c.flight_mode}",
                                  lambda: c.flight_mode not in UNARMABLE_MODES, HEARTBEAT_WAIT_S)

    def hold_from_thread(self) -> None:
        """Hold, callable from a thread while the event loop may be blocked (the watchdog's
        path): the asyncio plugin wraps MAVSDK's synchronous one, which this calls directly.
        It comes to rest first (REST_S), as `Supervisor.end` does before its Hold; MAVSDK's own
        thread streams the setpoint meanwhile."""
        assert self.offboard is not None
        if self._store_rest():
            time.sleep(REST_S)
        self.offboard._plugin.stop()

    def release_offboard(self) -> None:
        """Someone else has taken control: stop streaming without commanding anything (the
        offboard plugin destroyed, so MAVSDK's own 20 Hz re-sending stops as well)."""
        self._released = True
        if self.offboard is not None:
            with contextlib.suppress(Exception):
                self.offboard.destroy()

    async def land(self, timeout_s: float = 60.0, wait: bool = True,
                   request_timeout_s: float = 10.0) -> None:
        """Land; with `wait`, until the autopilot says it is on the ground."""
        assert self.action is not None
        await self._request("land", self.action.land(), request_timeout_s)
        if wait:
            await self.wait_until("landing", lambda: not self.cells.in_air, timeout_s)

    async def return_to_launch(self, timeout_s: float = 120.0) -> None:
        assert self.action is not None
        await self._request("return to launch", self.action.return_to_launch())
        await self.wait_until("the return and landing", lambda: not self.cells.in_air, timeout_s)
