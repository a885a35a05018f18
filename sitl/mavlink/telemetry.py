"""MAVLink messages built from the engine and the commander, and per-link stream schedules."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
import numpy.typing as npt
from pymavlink.dialects.v20 import common as mav

from sitl import __version__
from sitl.config import SimConfig
from sitl.engine import Engine
from sitl.engine.core import quat_to_euler
from sitl.engine.quat import rot
from sitl.mavlink.commander import Commander
from sitl.mavlink.geo import ned_to_global
from sitl.vehicle import Vehicle

Array = npt.NDArray[np.float64]
_NAN21 = [math.nan] * 21
_SENSORS = (mav.MAV_SYS_STATUS_SENSOR_3D_GYRO | mav.MAV_SYS_STATUS_SENSOR_3D_ACCEL
            | mav.MAV_SYS_STATUS_SENSOR_3D_MAG | mav.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
            | mav.MAV_SYS_STATUS_SENSOR_GPS | mav.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
            | mav.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
            | mav.MAV_SYS_STATUS_SENSOR_YAW_POSITION | mav.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
            | mav.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
            | mav.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | mav.MAV_SYS_STATUS_AHRS
            | mav.MAV_SYS_STATUS_SENSOR_BATTERY)
_CAPABILITIES = (mav.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | mav.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                 | mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT | mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                 | mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                 | mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2)


def _sw_version() -> int:
    """PX4's flight_sw_version layout: major.minor.patch, 255 = release."""
    major, minor, patch = (int(p) for p in (__version__.split(".") + ["0", "0"])[:3])
    return (major << 24) | (minor << 16) | (patch << 8) | 255


STREAMABLE = frozenset({
    "HEARTBEAT", "SYS_STATUS", "EXTENDED_SYS_STATE", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT",
    "ATTITUDE", "ATTITUDE_QUATERNION", "ODOMETRY", "POSITION_TARGET_LOCAL_NED", "ATTITUDE_TARGET",
    "VFR_HUD", "GPS_RAW_INT", "SYSTEM_TIME", "BATTERY_STATUS", "HOME_POSITION", "AUTOPILOT_VERSION",
    "TIMESYNC",
})


class Telemetry:
    """Builds every message the emulator can send (STREAMABLE), from the current state."""

    def __init__(self, engine: Engine, commander: Commander, config: SimConfig,
                 vehicle: Vehicle, instance: int) -> None:
        self.engine = engine
        self.commander = commander
        self.config = config
        self.vehicle = vehicle
        self.instance = instance
        self.builders: Mapping[str, Callable[[], Any]] = {
            "HEARTBEAT": self.heartbeat, "SYS_STATUS": self.sys_status,
            "EXTENDED_SYS_STATE": self.extended_sys_state,
            "LOCAL_POSITION_NED": self.local_position_ned,
            "GLOBAL_POSITION_INT": self.global_position_int, "ATTITUDE": self.attitude,
            "ATTITUDE_QUATERNION": self.attitude_quaternion, "ODOMETRY": self.odometry,
            "POSITION_TARGET_LOCAL_NED": self.position_target, "ATTITUDE_TARGET": self.attitude_target,
            "VFR_HUD": self.vfr_hud, "GPS_RAW_INT": self.gps_raw_int, "SYSTEM_TIME": self.system_time,
            "BATTERY_STATUS": self.battery_status, "HOME_POSITION": self.home_position,
            "AUTOPILOT_VERSION": self.autopilot_version, "TIMESYNC": self.timesync_request,
        }

    # ------------------------------------------------------------------ helpers
    @property
    def time_boot_ms(self) -> int:
        return int(self.engine.t * 1000.0) & 0xFFFFFFFF  # simulated time, as PX4 lockstep

    @property
    def time_usec(self) -> int:
        return int(self.engine.t * 1e6)

    # The state messages carry the estimate, stamped with the time it was valid (PX4 stamps
    # vehicle_local_position with the EKF's sample time): older than now by the output delay.
    @property
    def estimate_ms(self) -> int:
        return round(float(self.engine.estimate_time[0]) * 1000.0) & 0xFFFFFFFF

    @property
    def estimate_us(self) -> int:
        return round(float(self.engine.estimate_time[0]) * 1e6)

    def _state(self) -> tuple[Array, Array, Array]:
        """The published estimate: position (m, NED), velocity (m/s), attitude quaternion."""
        e = self.engine
        return e.estimate_position[0], e.estimate_velocity[0], e.estimate_quaternion[0]

    def _global(self, x: float, y: float, z: float) -> tuple[float, float, float]:
        h = self.config.home
        return ned_to_global(x, y, z, h.latitude_deg, h.longitude_deg, h.altitude_m)

    def _euler(self) -> tuple[float, float, float]:
        r, p, y = quat_to_euler(self.engine.estimate_quaternion[0])
        return float(r), float(p), float(y)

    def _battery_electrics(self) -> tuple[float, float]:
        """Pack voltage (V) and current (A) now (battery.py)."""
        return self.commander.battery.electrics(self.engine.t, self.commander.armed,
                                                float(np.mean(self.engine.motor_commands[0])))

    # ------------------------------------------------------------------ messages
    def heartbeat(self) -> Any:
        c = self.commander
        return mav.MAVLink_heartbeat_message(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4,
                                             c.mode.base_mode(c.armed), c.mode.custom_mode,
                                             c.system_status, 3)

    def sys_status(self) -> Any:
        volts, amps = self._battery_electrics()
        health = _SENSORS | (mav.MAV_SYS_STATUS_PREARM_CHECK
                             if self.commander.prearm_failure() is None else 0)
        present = _SENSORS | mav.MAV_SYS_STATUS_PREARM_CHECK
        # The fence: present and enabled when configured, and healthy unless breached, also
        # when absent (as ArduPilot): MAVProxy's fence module starts "healthy" and says "fence
        # breach" at the first SYS_STATUS whose health lacks the bit, fence or none.
        if self.commander.fence_enabled:
            present |= mav.MAV_SYS_STATUS_GEOFENCE
        if not self.commander.fence_breached:
            health |= mav.MAV_SYS_STATUS_GEOFENCE
        return mav.MAVLink_sys_status_message(present, present, health, 100, int(volts * 1000),
                                              int(amps * 100), int(self.commander.battery.remaining * 100),
                                              0, 0, 0, 0, 0, 0)

    def extended_sys_state(self) -> Any:
        return mav.MAVLink_extended_sys_state_message(mav.MAV_VTOL_STATE_UNDEFINED,
                                                      self.commander.landed_state)

    def local_position_ned(self) -> Any:
        p, v, _ = self._state()
        return mav.MAVLink_local_position_ned_message(self.estimate_ms, *map(float, p),
                                                      *map(float, v))

    def global_position_int(self) -> Any:
        p, v, _ = self._state()
        lat, lon, alt = self._global(*map(float, p))
        home_alt = self._global(*map(float, self.commander.home))[2]
        hdg = round(math.degrees(self._euler()[2]) * 100) % 36000
        return mav.MAVLink_global_position_int_message(
            self.estimate_ms, round(lat * 1e7), round(lon * 1e7), int(alt * 1000),
            int((alt - home_alt) * 1000), *(round(float(c) * 100) for c in v), hdg)

    def attitude(self) -> Any:
        w = self.engine.body_rates[0]
        return mav.MAVLink_attitude_message(self.estimate_ms, *self._euler(), *map(float, w))

    def attitude_quaternion(self) -> Any:
        q, w = self.engine.estimate_quaternion[0], self.engine.body_rates[0]
        return mav.MAVLink_attitude_quaternion_message(self.estimate_ms, *map(float, q),
                                                       *map(float, w), [0.0, 0.0, 0.0, 0.0])

    def odometry(self) -> Any:
        e = self.engine
        p, v, q = self._state()
        r = np.array(rot(*map(float, q))).reshape(3, 3)
        v_body = r.T @ v
        return mav.MAVLink_odometry_message(
            self.estimate_us, mav.MAV_FRAME_LOCAL_NED, mav.MAV_FRAME_BODY_FRD,
            *map(float, p), [float(c) for c in q], *map(float, v_body),
            *map(float, e.body_rates[0]), _NAN21, _NAN21, 0, mav.MAV_ESTIMATOR_TYPE_NAIVE, 100)

    def position_target(self) -> Any:
        sp = self.commander.setpoint
        values = (*sp.position, *sp.velocity, *sp.acceleration)
        mask = sum(1 << i for i, v in enumerate(values) if not math.isfinite(v))
        mask |= (1 << 10) if not math.isfinite(sp.yaw) else 0
        mask |= (1 << 11) if not math.isfinite(sp.yaw_rate) else 0
        return mav.MAVLink_position_target_local_ned_message(
            self.time_boot_ms, mav.MAV_FRAME_LOCAL_NED, mask, *values, sp.yaw, sp.yaw_rate)

    def attitude_target(self) -> Any:
        q = [float(c) for c in self.engine.attitude_setpoint[0]]
        return mav.MAVLink_attitude_target_message(self.time_boot_ms, 0, q, 0.0, 0.0, 0.0,
                                                   float(self.engine.thrust_setpoint[0]))

    def vfr_hud(self) -> Any:
        p, v, _ = self._state()
        alt = self._global(*map(float, p))[2]
        heading = round(math.degrees(self._euler()[2])) % 360
        throttle = round(100 * float(self.engine.thrust_setpoint[0]))
        speed = float(np.hypot(v[0], v[1]))
        return mav.MAVLink_vfr_hud_message(speed, speed, heading, throttle, alt, -float(v[2]))

    def gps_raw_int(self) -> Any:
        p, v, _ = self._state()
        lat, lon, alt = self._global(*map(float, p))
        cog = round(math.degrees(math.atan2(v[1], v[0])) * 100) % 36000
        return mav.MAVLink_gps_raw_int_message(
            self.time_usec, mav.GPS_FIX_TYPE_3D_FIX, round(lat * 1e7), round(lon * 1e7),
            int(alt * 1000), 80, 120, round(float(np.hypot(v[0], v[1])) * 100), cog, 12)

    def timesync_request(self) -> Any:
        """PX4 starts TIMESYNC itself (about 10 Hz on its onboard link): tc1 = 0, ts1 = its time
        now (ns), which a companion can read as a clock stamp or answer."""
        return mav.MAVLink_timesync_message(0, int(self.engine.t * 1e9))

    def system_time(self) -> Any:
        return mav.MAVLink_system_time_message(int(time.time() * 1e6), self.time_boot_ms)

    def battery_status(self) -> Any:
        volts, amps = self._battery_electrics()
        cells = min(self.vehicle.battery_cells, 10)
        cell_mv = int(volts / self.vehicle.battery_cells * 1000)
        voltages = [cell_mv] * cells + [0xFFFF] * (10 - cells)
        battery = self.commander.battery
        return mav.MAVLink_battery_status_message(
            0, mav.MAV_BATTERY_FUNCTION_ALL, mav.MAV_BATTERY_TYPE_LIPO, 0x7FFF, voltages,
            int(amps * 100), int(battery.consumed_mah), -1, int(battery.remaining * 100), 0,
            battery.charge_state, [0, 0, 0, 0], 0, 0)

    def home_position(self) -> Any:
        x, y, z = (float(c) for c in self.commander.home)
        lat, lon, alt = self._global(x, y, z)
        return mav.MAVLink_home_position_message(round(lat * 1e7), round(lon * 1e7),
                                                 int(alt * 1000), x, y, z, [1.0, 0.0, 0.0, 0.0],
                                                 0.0, 0.0, 0.0, self.time_usec)

    def autopilot_version(self) -> Any:
        uid = 0x53494D0000000000 | self.instance  # "SIM" + instance: stable per instance
        return mav.MAVLink_autopilot_version_message(
            _CAPABILITIES, _sw_version(), 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, uid, [0] * 18)

    def statustext(self, severity: int, text: str) -> Any:
        return mav.MAVLink_statustext_message(severity, text.encode("ascii", "replace")[:50], 0, 0)


class StreamSchedule:
    """When each stream of one link is next due, in simulated time."""

    def __init__(self, rates_hz: Mapping[str, float]) -> None:
        self.defaults = dict(rates_hz)
        self.period: dict[str, float] = {}
        self.due: dict[str, float] = {}
        for name, hz in rates_hz.items():
            self.set_rate(name, hz, now=0.0)

    def set_rate(self, name: str, hz: float, now: float) -> None:
        """hz <= 0 stops the stream."""
        if hz <= 0:
            self.period.pop(name, None)
            self.due.pop(name, None)
            return
        self.period[name] = 1.0 / hz
        self.due[name] = now

    def set_interval_us(self, name: str, interval_us: float, now: float) -> None:
        """SET_MESSAGE_INTERVAL semantics: 0 = default rate, -1 = stop, else the interval."""
        if interval_us == 0:
            self.set_rate(name, self.defaults.get(name, 0.0), now)
        elif interval_us < 0:
            self.set_rate(name, 0.0, now)
        else:
            self.set_rate(name, 1e6 / interval_us, now)

    def take_due(self, now: float) -> list[str]:
        """Names due at `now`; each is rescheduled one period on (or from now, if far behind)."""
        out = []
        for name, due in self.due.items():
            if due <= now + 1e-9:
                out.append(name)
                nxt = due + self.period[name]
                self.due[name] = nxt if nxt > now else now + self.period[name]
        return out
