"""What the emulator does with each incoming MAVLink message (PX4's receiver and command path)."""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
from pymavlink.dialects.v20 import common as mav

from sitl.engine import Engine
from sitl.mavlink.codec import decode_param, encode_param, param_id
from sitl.mavlink.commander import ACCEPTED, DENIED, UNSUPPORTED, Commander
from sitl.mavlink.modes import FlightMode
from sitl.mavlink.navigator import Setpoint
from sitl.mavlink.params import ParamTable
from sitl.mavlink.signing import is_signed
from sitl.mavlink.simparams import inject_failure
from sitl.mavlink.telemetry import Telemetry

if TYPE_CHECKING:
    from sitl.mavlink.link import Link

log = logging.getLogger(__name__)

FORCE_MAGIC = 21196  # COMPONENT_ARM_DISARM param2 that forces arming or disarming
_LOCAL_FRAMES = (mav.MAV_FRAME_LOCAL_NED, mav.MAV_FRAME_LOCAL_OFFSET_NED, mav.MAV_FRAME_BODY_NED,
                 mav.MAV_FRAME_BODY_OFFSET_NED)
_ACC_LIMIT = 20.0  # m/s^2: an acceleration feed-forward beyond 2 g is clipped, not obeyed


def setpoint_from_local_ned(msg: Any, position: np.ndarray, yaw: float) -> Setpoint | str:
    """A SET_POSITION_TARGET_LOCAL_NED as an absolute NED setpoint, or why it is ignored.

    Bits of type_mask set = field ignored (0-2 position, 3-5 velocity, 6-8 acceleration,
    9 force, 10 yaw, 11 yaw rate). Any used field that is not finite drops the whole message.
    """
    mask = int(msg.type_mask)
    frame = int(msg.coordinate_frame)
    if frame not in _LOCAL_FRAMES:
        return f"frame {frame} unsupported"
    used = [not mask & (1 << b) for b in range(12)]
    if any(used[6:9]) and mask & (1 << 9):  # bit 9 set: the acceleration fields are a force
        return "force setpoints unsupported"
    raw = [msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz, msg.afx, msg.afy, msg.afz]
    values = [float(v) if used[i] else math.nan for i, v in enumerate(raw)]
    yaw_sp = float(msg.yaw) if used[10] else math.nan
    yaw_rate = float(msg.yaw_rate) if used[11] else math.nan
    for i, v in enumerate(values):
        if used[i] and not math.isfinite(v):
            return "non-finite setpoint"
    if (used[10] and not math.isfinite(yaw_sp)) or (used[11] and not math.isfinite(yaw_rate)):
        return "non-finite yaw setpoint"
    if not any(used[:9]) and not used[10] and not used[11]:
        return "empty setpoint"
    pos, vel, acc = np.array(values[0:3]), np.array(values[3:6]), np.array(values[6:9])
    if frame in (mav.MAV_FRAME_BODY_NED, mav.MAV_FRAME_BODY_OFFSET_NED):
        c, s = math.cos(yaw), math.sin(yaw)  # PX4: body frames turn with the heading only
        rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        pos, vel, acc = (np.where(np.isnan(v), np.nan, rz @ np.nan_to_num(v))  # NaN: not given
                         for v in (pos, vel, acc))
    if frame != mav.MAV_FRAME_LOCAL_NED:
        pos = pos + position  # offset frames: relative to where the vehicle is
    acc = np.clip(acc, -_ACC_LIMIT, _ACC_LIMIT)
    return Setpoint(_t3(pos), _t3(vel), _t3(acc), yaw_sp, yaw_rate)


def _t3(v: np.ndarray) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


class Autopilot(Protocol):
    """What the Dispatcher uses of the server (SitlServer): the vehicle's parts, read-only,
    and two helpers."""

    @property
    def system_id(self) -> int: ...
    @property
    def commander(self) -> Commander: ...
    @property
    def engine(self) -> Engine: ...  # simulated time, the sensed position
    @property
    def params(self) -> ParamTable: ...
    @property
    def telemetry(self) -> Telemetry: ...  # its builders: what can be streamed or requested

    def message_name(self, msg_id: float) -> str | None:
        """The MAVLink message with this id, if any."""

    def send_now(self, link: Link, name: str) -> None:
        """Build message `name` now and send it on `link`."""


class Dispatcher:
    """Routes each message addressed to this autopilot; answers on the link it came from."""

    def __init__(self, server: Autopilot) -> None:
        self.server = server
        self.commander: Commander = server.commander
        self.ignored: dict[str, int] = {}
        self._handlers: dict[str, Callable[[Link, Any], None]] = {
            "COMMAND_LONG": self.command, "COMMAND_INT": self.command,
            "SET_POSITION_TARGET_LOCAL_NED": self.set_position_target,
            "PARAM_REQUEST_READ": self.param_request_read,
            "PARAM_REQUEST_LIST": self.param_request_list, "PARAM_SET": self.param_set,
            "PING": self.ping, "TIMESYNC": self.timesync,
            "MISSION_REQUEST_LIST": self.mission_request_list, "MISSION_COUNT": self.mission_count,
            "SETUP_SIGNING": self.setup_signing,
        }
        self._commands: dict[int, Callable[[Link, Any, list[float]], int]] = {
            mav.MAV_CMD_COMPONENT_ARM_DISARM: self.cmd_arm_disarm,
            mav.MAV_CMD_DO_SET_MODE: self.cmd_set_mode,
            mav.MAV_CMD_NAV_TAKEOFF: lambda _l, _m, p: self.commander.takeoff(p[6]),
            mav.MAV_CMD_NAV_LAND: lambda _l, _m, _p: self.commander.set_mode(FlightMode.AUTO_LAND),
            mav.MAV_CMD_NAV_RETURN_TO_LAUNCH:
                lambda _l, _m, _p: self.commander.set_mode(FlightMode.AUTO_RTL),
            mav.MAV_CMD_NAV_LOITER_UNLIM:
                lambda _l, _m, _p: self.commander.set_mode(FlightMode.AUTO_LOITER),
            mav.MAV_CMD_SET_MESSAGE_INTERVAL: self.cmd_set_message_interval,
            mav.MAV_CMD_REQUEST_MESSAGE: self.cmd_request_message,
            mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
                lambda link, _m, _p: self._after_ack(link, "AUTOPILOT_VERSION"),
            mav.MAV_CMD_GET_HOME_POSITION: lambda link, _m, _p: self._after_ack(link, "HOME_POSITION"),
            mav.MAV_CMD_INJECT_FAILURE: self.cmd_inject_failure,
        }
        self._pending: list[tuple[Link, str]] = []

    @property
    def system_id(self) -> int:
        return self.server.system_id

    def for_us(self, msg: Any, component_field: str = "target_component") -> bool:
        """Addressed to this system (or broadcast) and to the autopilot component (or all)."""
        target = getattr(msg, "target_system", 0)
        component = getattr(msg, component_field, 0)
        return target in (0, self.system_id) and component in (0, mav.MAV_COMP_ID_AUTOPILOT1)

    def handle(self, link: Link, msg: Any) -> None:
        name = msg.get_type()
        handler = self._handlers.get(name)
        if handler is None:
            self.ignored[name] = self.ignored.get(name, 0) + 1
            return
        handler(link, msg)

    # ------------------------------------------------------------------ commands
    def command(self, link: Link, msg: Any) -> None:
        if not self.for_us(msg):
            return
        if msg.get_type() == "COMMAND_INT":  # x, y are degE7; treat them as params 5 and 6
            params = [msg.param1, msg.param2, msg.param3, msg.param4, msg.x * 1e-7, msg.y * 1e-7,
                      msg.z]
        else:
            params = [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6,
                      msg.param7]
        handler = self._commands.get(int(msg.command))
        result = UNSUPPORTED if handler is None else handler(link, msg, [float(p) for p in params])
        link.send(mav.MAVLink_command_ack_message(msg.command, result, 0, 0, msg.get_srcSystem(),
                                                  msg.get_srcComponent()))
        for pending_link, name in self._pending:  # messages a command asked for, after its ack
            self.server.send_now(pending_link, name)
        self._pending.clear()

    def _after_ack(self, link: Link, name: str) -> int:
        self._pending.append((link, name))
        return ACCEPTED

    def cmd_arm_disarm(self, _link: Link, _msg: Any, p: list[float]) -> int:
        force = math.isfinite(p[1]) and round(p[1]) == FORCE_MAGIC
        if p[0] == 1.0:
            return self.commander.arm(force)
        if p[0] == 0.0:
            return self.commander.disarm(force)
        return DENIED

    def cmd_set_mode(self, _link: Link, _msg: Any, p: list[float]) -> int:
        base = int(p[0]) if math.isfinite(p[0]) else 0
        if not base & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return UNSUPPORTED  # only PX4 custom modes are meaningful here
        main = int(p[1]) if math.isfinite(p[1]) else 0
        sub = int(p[2]) if math.isfinite(p[2]) else 0
        mode = FlightMode.from_main_sub(main, sub)
        if mode is None:
            return UNSUPPORTED
        return self.commander.set_mode(mode)

    def cmd_set_message_interval(self, link: Link, _msg: Any, p: list[float]) -> int:
        name = self.server.message_name(p[0])
        if name is None or name not in self.server.telemetry.builders or name == "HEARTBEAT":
            return UNSUPPORTED  # heartbeats keep 1 Hz of wall-clock time, always
        if not math.isfinite(p[1]):
            return DENIED
        link.streams.set_interval_us(name, p[1], self.server.engine.t)
        return ACCEPTED

    def cmd_request_message(self, link: Link, _msg: Any, p: list[float]) -> int:
        name = self.server.message_name(p[0])
        if name is None or name not in self.server.telemetry.builders:
            return UNSUPPORTED
        return self._after_ack(link, name)

    def cmd_inject_failure(self, _link: Link, _msg: Any, p: list[float]) -> int:
        return inject_failure(self.server.params, self.server.engine, self.commander.emit, p)

    # ------------------------------------------------------------------ offboard
    def set_position_target(self, _link: Link, msg: Any) -> None:
        if not self.for_us(msg):
            return
        sp = setpoint_from_local_ned(msg, self.server.engine.sensed_position[0], self.commander.yaw)
        if isinstance(sp, str):
            self.ignored[f"SET_POSITION_TARGET_LOCAL_NED ({sp})"] = (
                self.ignored.get(f"SET_POSITION_TARGET_LOCAL_NED ({sp})", 0) + 1)
            return
        self.commander.offboard_setpoint(sp)

    # ------------------------------------------------------------------ parameters
    def _param_value(self, link: Link, name: str) -> None:
        params = self.server.params
        spec = params.spec(name)
        link.send(mav.MAVLink_param_value_message(
            name.encode("ascii"), encode_param(params[name], spec.param_type), spec.param_type,
            len(params), params.index(name)))

    def param_request_read(self, link: Link, msg: Any) -> None:
        if not self.for_us(msg):
            return
        params = self.server.params
        name = param_id(msg.param_id) if msg.param_index < 0 else params.name_at(msg.param_index)
        if name is not None and name in params:
            self._param_value(link, name)  # unknown names: silence, as PX4

    def param_request_list(self, link: Link, msg: Any) -> None:
        if self.for_us(msg):
            for name in self.server.params:
                self._param_value(link, name)

    def param_set(self, link: Link, msg: Any) -> None:
        if not self.for_us(msg):
            return
        params = self.server.params
        name = param_id(msg.param_id)
        if name not in params:
            return
        spec = params.spec(name)
        if int(msg.param_type) != spec.param_type:
            reason: str | None = f"{name}: wrong type {msg.param_type}, expected {spec.param_type}"
        else:
            reason = params.set(name, decode_param(float(msg.param_value), spec.param_type))
        if reason is not None:
            self.commander.emit(mav.MAV_SEVERITY_WARNING, f"param refused: {reason}"[:50])
            log.warning("PARAM_SET refused: %s", reason)
        self._param_value(link, name)  # the echo carries the value in force, refused or not

    # ------------------------------------------------------------------ small protocols
    def ping(self, link: Link, msg: Any) -> None:
        if msg.target_system == 0 and msg.target_component == 0:  # a request, not a reply
            link.send(mav.MAVLink_ping_message(msg.time_usec, msg.seq, msg.get_srcSystem(),
                                               msg.get_srcComponent()))

    def timesync(self, link: Link, msg: Any) -> None:
        if msg.tc1 == 0:
            # pymavlink's TIMESYNC has no target fields here: (tc1, ts1) only
            link.send(mav.MAVLink_timesync_message(int(self.server.engine.t * 1e9), msg.ts1))

    def mission_request_list(self, link: Link, msg: Any) -> None:
        if self.for_us(msg):  # no missions in this emulator: an empty list, so GCSs move on
            link.send(mav.MAVLink_mission_count_message(msg.get_srcSystem(), msg.get_srcComponent(),
                                                        0, msg.mission_type))

    def mission_count(self, link: Link, msg: Any) -> None:
        if self.for_us(msg):
            link.send(mav.MAVLink_mission_ack_message(msg.get_srcSystem(), msg.get_srcComponent(),
                                                      mav.MAV_MISSION_UNSUPPORTED, msg.mission_type))

    def setup_signing(self, link: Link, msg: Any) -> None:
        """PX4's check_for_signing: store the key (and its file); no answer, as PX4."""
        if not self.for_us(msg):
            return
        key = bytes(int(b) & 0xFF for b in msg.secret_key)  # pymavlink gives a list of ints
        outcome = link.check.key.setup(key, int(msg.initial_timestamp), is_signed(msg))
        log.warning("SETUP_SIGNING from %d/%d on the %s link: %s", msg.get_srcSystem(),
                    msg.get_srcComponent(), link.name, outcome)
