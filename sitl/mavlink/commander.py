"""PX4's commander for one vehicle: arming and pre-arm checks, modes, failsafes, auto-disarm.

It turns the current mode (or the companion's offboard stream) into the engine's setpoint
each commander period, in simulated time, and explains refusals in STATUSTEXT as PX4 does.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mav

from sitl.engine import Engine
from sitl.engine.quat import yaw_of
from sitl.mavlink.battery import CRITICAL, Battery
from sitl.mavlink.modes import NEEDS_RC, FlightMode
from sitl.mavlink.navigator import Brake, Hold, Land, Return, Setpoint, Takeoff, Task
from sitl.mavlink.params import ParamTable

log = logging.getLogger(__name__)

Emit = Callable[[int, str], None]  # (MAV_SEVERITY, text) -> STATUSTEXT
ACCEPTED = int(mav.MAV_RESULT_ACCEPTED)
REJECTED = int(mav.MAV_RESULT_TEMPORARILY_REJECTED)
DENIED = int(mav.MAV_RESULT_DENIED)
UNSUPPORTED = int(mav.MAV_RESULT_UNSUPPORTED)

_OFFBOARD_LOSS_ACTIONS = {  # COM_OBL_RC_ACT; without RC the stick modes fall back to Return
    0: FlightMode.AUTO_RTL, 1: FlightMode.AUTO_RTL, 2: FlightMode.AUTO_RTL,
    3: FlightMode.AUTO_RTL, 4: FlightMode.AUTO_LAND, 5: FlightMode.AUTO_LOITER,
}
# the automatic modes that take over from an Offboard setpoint's motion (navigator.Brake)
TAKEN_OVER = frozenset({FlightMode.AUTO_LOITER, FlightMode.AUTO_LAND, FlightMode.AUTO_RTL})
_GEOFENCE_ACTIONS = {2: FlightMode.AUTO_LOITER, 3: FlightMode.AUTO_RTL, 5: FlightMode.AUTO_LAND}


@dataclass
class OffboardSetpoint:
    """The latest SET_POSITION_TARGET_LOCAL_NED, resolved to absolute NED, and when it came."""

    setpoint: Setpoint
    received_t: float  # s, simulated time


class Commander:
    """Arming, modes and failsafes of vehicle 0 of `engine` (the server runs N = 1)."""

    def __init__(self, engine: Engine, params: ParamTable, emit: Emit,
                 land_detect_s: float = 0.3, home_amsl_m: float = 0.0) -> None:
        self.engine = engine
        self.home_amsl_m = home_amsl_m  # m, altitude of the local origin above mean sea level
        self.params = params
        self.emit = emit
        self.land_detect_s = land_detect_s
        self.armed = False
        self.mode = FlightMode.AUTO_LOITER
        self.failsafe = False
        self.home = np.array(engine.position[0])
        self.home_changed = True
        self.battery = Battery(params, engine.vehicle, engine.t)
        self.offboard: OffboardSetpoint | None = None
        self._task: Task | None = None
        self._brake: Brake | None = None  # PX4's takeover from Offboard, braking to rest
        self._landed_for = 0.0
        self._armed_at = 0.0
        self._took_off = False
        self._was_landed = True
        self._fence_breached = False
        self._battery_warned = 0
        self._fence_refusals = 0
        self._takeoff_alt = params["MIS_TAKEOFF_ALT"]
        self._last_t = engine.t
        self._current = Setpoint()
        self._enter(FlightMode.AUTO_LOITER)

    # ------------------------------------------------------------------ state read-outs
    @property
    def landed(self) -> bool:
        return bool(self.engine.contact_time[0] >= self.land_detect_s)

    @property
    def landed_state(self) -> int:
        if self.landed:
            return int(mav.MAV_LANDED_STATE_ON_GROUND)
        if self.mode == FlightMode.AUTO_TAKEOFF:
            return int(mav.MAV_LANDED_STATE_TAKEOFF)
        if self.mode == FlightMode.AUTO_LAND or (
                isinstance(self._task, Return) and self._task.phase == "land"):
            return int(mav.MAV_LANDED_STATE_LANDING)
        return int(mav.MAV_LANDED_STATE_IN_AIR)

    @property
    def system_status(self) -> int:
        if self.failsafe:
            return int(mav.MAV_STATE_CRITICAL)
        return int(mav.MAV_STATE_ACTIVE if self.armed else mav.MAV_STATE_STANDBY)

    @property
    def setpoint(self) -> Setpoint:
        """What the flight controller is tracking now."""
        return self._current

    def offboard_fresh(self, t: float) -> bool:
        return (self.offboard is not None
                and t - self.offboard.received_t <= self.params["COM_OF_LOSS_T"])

    @property
    def fence_enabled(self) -> bool:
        """A fence is configured (GF_MAX_HOR_DIST or GF_MAX_VER_DIST above 0)."""
        return self.params["GF_MAX_HOR_DIST"] > 0 or self.params["GF_MAX_VER_DIST"] > 0

    @property
    def fence_breached(self) -> bool:
        """The vehicle is outside the fence now (checked in the air, as PX4's geofence)."""
        return self._fence_breached

    def prearm_failure(self) -> str | None:
        """The first failing pre-arm check, in PX4's words, or None when arming is allowed."""
        if not np.isfinite(self.engine.state.x[0]).all():
            return "estimator not ready"
        if not self.landed:
            return "vehicle not landed"
        if self.battery.level == CRITICAL:
            return "battery critically low"
        if self._outside_fence(self.engine.sensed_position[0]):
            return "vehicle outside the geofence"
        if self.mode in (FlightMode.AUTO_LAND, FlightMode.AUTO_RTL):
            return f"mode {self.mode.name} is not armable"
        if self.mode == FlightMode.OFFBOARD and not self.offboard_fresh(self.engine.t):
            return "no offboard setpoint stream"
        return None

    # ------------------------------------------------------------------ requests
    def arm(self, force: bool = False) -> int:
        if self.armed:
            return ACCEPTED
        reason = None if force else self.prearm_failure()
        if reason is not None:
            self.emit(mav.MAV_SEVERITY_CRITICAL, f"Arming denied: {reason}")
            return REJECTED  # current PX4 Commander answers a refused arm so
        self.armed = True
        self._armed_at = self.engine.t
        self._took_off = False
        self._landed_for = 0.0
        self.failsafe = False
        if self.landed:
            self.home = np.array(self.engine.sensed_position[0])  # PX4 sets home where it arms
            self.home_changed = True
        self.emit(mav.MAV_SEVERITY_INFO, "Armed by external command")
        if self.mode != FlightMode.OFFBOARD:
            self._enter(self.mode)
        return ACCEPTED

    def disarm(self, force: bool = False, reason: str = "external command") -> int:
        if not self.armed:
            return ACCEPTED
        if not force and not self.landed:
            self.emit(mav.MAV_SEVERITY_CRITICAL, "Disarming denied: not landed")
            return DENIED
        self.armed = False
        self.failsafe = False
        self.emit(mav.MAV_SEVERITY_INFO, f"Disarmed by {reason}")
        if self.mode in (FlightMode.AUTO_LAND, FlightMode.AUTO_RTL, FlightMode.AUTO_TAKEOFF):
            self._enter(FlightMode.AUTO_LOITER)
        return ACCEPTED

    def set_mode(self, mode: FlightMode) -> int:
        """DO_SET_MODE: switch if PX4 would, else TEMPORARILY_REJECTED with the reason."""
        if mode == self.mode:
            self.failsafe = False
            return ACCEPTED
        if mode in NEEDS_RC:
            self.emit(mav.MAV_SEVERITY_CRITICAL, f"Switching to {mode.name} denied: no RC")
            return REJECTED
        if mode in (FlightMode.AUTO_MISSION, FlightMode.AUTO_READY):
            self.emit(mav.MAV_SEVERITY_CRITICAL, "Switching to Mission denied: no mission")
            return REJECTED
        if mode == FlightMode.OFFBOARD and not self.offboard_fresh(self.engine.t):
            self.emit(mav.MAV_SEVERITY_CRITICAL, "Switching to Offboard is currently not available")
            return REJECTED
        if mode == FlightMode.AUTO_TAKEOFF:
            return self.takeoff(math.nan)
        # Land and Return are accepted disarmed too, as PX4 >= 1.14 accepts any mode change
        # while disarmed (UserModeIntention::change); arming is then refused in them
        # (prearm_failure), so a ground station or companion switches to Hold to arm again.
        self.failsafe = False
        self._enter(mode)
        return ACCEPTED

    def takeoff(self, altitude_amsl: float) -> int:
        """NAV_TAKEOFF: MAVSDK sends NaN and sets MIS_TAKEOFF_ALT; a finite p7 is AMSL (m).

        As PX4's navigator (takeoff.cpp, set_takeoff_position, PX4 1.11-1.13): the target is
        home + MIS_TAKEOFF_ALT at least; a lower requested altitude (MAVProxy's `takeoff 3`
        sends 3 m, meant above home, which PX4 reads as AMSL) is raised to that minimum with a
        critical "Using minimum takeoff altitude"; NaN takes the minimum with an info. Never
        down: a vehicle already higher climbs no further. Above the fence ceiling: denied.
        """
        if not self.armed:
            self.emit(mav.MAV_SEVERITY_CRITICAL, "Takeoff denied: disarmed")
            return REJECTED
        minimum = self.params["MIS_TAKEOFF_ALT"]  # m above home
        altitude = minimum
        if math.isfinite(altitude_amsl):
            altitude = max(altitude_amsl - self._home_amsl(), minimum)
            if altitude_amsl - self._home_amsl() < minimum - 0.1:  # PX4: no complaint under 10 cm
                self.emit(mav.MAV_SEVERITY_CRITICAL, f"Using minimum takeoff altitude: {minimum:.2f} m")
        else:
            self.emit(mav.MAV_SEVERITY_INFO, f"Using minimum takeoff altitude: {minimum:.2f} m")
        height = float(self.home[2]) - float(self.engine.sensed_position[0, 2])  # m above home
        if altitude < height:
            altitude = height
            self.emit(mav.MAV_SEVERITY_CRITICAL, "Already higher than takeoff altitude")
        ceiling = self.params["GF_MAX_VER_DIST"] or math.inf
        if altitude > ceiling:
            self.emit(mav.MAV_SEVERITY_CRITICAL, f"Takeoff denied: altitude {altitude:.1f} m "
                                                 f"above the geofence ceiling {ceiling:g} m")
            return DENIED
        self._takeoff_alt = altitude
        self.failsafe = False
        self._enter(FlightMode.AUTO_TAKEOFF)
        return ACCEPTED

    def _home_amsl(self) -> float:
        """Home's altitude above mean sea level, m (the local origin's plus home's height)."""
        return self.home_amsl_m - float(self.home[2])

    def offboard_setpoint(self, sp: Setpoint) -> bool:
        """Store a setpoint from SET_POSITION_TARGET_LOCAL_NED; refuse it outside the fence."""
        p = np.array(sp.position)
        if np.isfinite(p).all() and self._outside_fence(p):
            self._fence_refusals += 1
            if self._fence_refusals % 50 == 1:  # say it, but do not flood the link
                self.emit(mav.MAV_SEVERITY_WARNING, "Geofence: setpoint outside the fence refused")
            return False
        self.offboard = OffboardSetpoint(sp, self.engine.t)
        return True

    def stalled(self, seconds: float) -> None:
        """The process stood still for `seconds` (simulated): count them against COM_OF_LOSS_T.

        Simulated time stops with the process, so without this a pause would go unnoticed and
        the setpoints queued meanwhile would be flown as if on time. A real autopilot's
        offboard timer keeps running: the pause ages the last setpoint, and a pause longer than
        the timeout is an offboard loss, acted on now, before any later setpoint can refresh it.
        """
        if self.offboard is not None:
            self.offboard = OffboardSetpoint(self.offboard.setpoint,
                                             self.offboard.received_t - seconds)
        if (self.armed and not self.landed and self.mode == FlightMode.OFFBOARD
                and not self.offboard_fresh(self.engine.t)):
            self._offboard_lost()

    # ------------------------------------------------------------------ the periodic step
    def update(self) -> None:
        """One commander period: battery, land detector, failsafes, then the engine setpoint."""
        t = self.engine.t
        dt = max(0.0, t - self._last_t)
        self._last_t = t
        self._battery(dt)
        landed = self.landed
        if self.armed:
            self._auto_disarm(landed, dt)
        if self.armed and not landed:
            self._took_off = True
            self._check_fence()
            if self.mode == FlightMode.OFFBOARD and not self.offboard_fresh(t):
                self._offboard_lost()
        if self._was_landed != landed and self.armed:
            self.emit(mav.MAV_SEVERITY_INFO, "Landing detected" if landed else "Takeoff detected")
        self._was_landed = landed
        self._current = self._next_setpoint(t, dt)
        idle = landed and not (self.mode == FlightMode.AUTO_TAKEOFF
                               or self._current.wants_climb(float(self.engine.position[0, 2])))
        self.engine.set_armed(self.armed, idle=idle and self.armed)
        sp = self._current
        self.engine.set_setpoint(position=sp.position, velocity=sp.velocity,
                                 acceleration=sp.acceleration, yaw=sp.yaw, yaw_rate=sp.yaw_rate)

    def _next_setpoint(self, t: float, dt: float) -> Setpoint:
        if self.mode == FlightMode.OFFBOARD:
            if self.offboard is not None and self.offboard_fresh(t):
                return self.offboard.setpoint
            return Setpoint(self._position(), (0.0, 0.0, 0.0))  # stale stream: stay put
        if self._task is None:
            self._enter(FlightMode.AUTO_LOITER)
        assert self._task is not None
        if self._brake is not None:
            sp = self._brake.step(dt)
            if self._brake.done:
                self._brake = None
            return Setpoint(sp.position, sp.velocity, sp.acceleration, yaw=self._task.yaw)
        sp = self._task.step(t, self.engine.sensed_position[0], dt)
        if self._task.done and isinstance(self._task, Takeoff):
            self._enter(FlightMode.AUTO_LOITER, target=self._task.target)
        return sp

    # ------------------------------------------------------------------ internals
    @property
    def yaw(self) -> float:
        """Current heading, rad."""
        return float(yaw_of(*(float(c) for c in self.engine.sensed_quaternion[0])))

    def _position(self) -> tuple[float, float, float]:
        p = self.engine.sensed_position[0]
        return (float(p[0]), float(p[1]), float(p[2]))

    def _enter(self, mode: FlightMode, target: tuple[float, float, float] | None = None) -> None:
        p = self._position()
        home = (float(self.home[0]), float(self.home[1]), float(self.home[2]))
        yaw = self.yaw

        def land() -> Land:  # Land alone, or the last phase of Return
            return Land((p[0], p[1]), home[2], self.params["MPC_LAND_ALT1"],
                        self.params["MPC_LAND_SPEED"], self.params["MPC_Z_VEL_MAX_DN"], yaw)

        self._task = None
        self._brake = self._takeover() if (
            self.mode == FlightMode.OFFBOARD and mode in TAKEN_OVER and self.armed
            and not self.landed) else None
        if mode == FlightMode.AUTO_LOITER:
            self._task = Hold(target or p, yaw)
        elif mode == FlightMode.AUTO_TAKEOFF:
            self._task = Takeoff(p, home[2], self._takeoff_alt,
                                 self.params["MPC_TKO_SPEED"], yaw)
        elif mode == FlightMode.AUTO_LAND:
            self._task = land()
        elif mode == FlightMode.AUTO_RTL:
            self._task = Return(p, home, self.params["RTL_RETURN_ALT"],
                                self.params["MPC_Z_VEL_MAX_UP"], self.params["MPC_XY_CRUISE"],
                                self.params["NAV_ACC_RAD"], land(), yaw)
        self.mode = mode
        log.info("mode %s", mode.name)

    def _takeover(self) -> Brake:
        """PX4's trajectory reset to the last Offboard setpoint (navigator.Brake): its position
        and velocity where given (else the vehicle's), and the acceleration the position
        controller made of them, a = K_v (v_sp + K_p (p_sp - p) - v), within the limits."""
        p = np.array(self._position())
        v = np.array(self.engine.sensed_velocity[0], dtype=float)
        sp = self.offboard.setpoint if self.offboard is not None else Setpoint()
        p_sp, v_sp = np.array(sp.position), np.array(sp.velocity)
        p_sp = np.where(np.isfinite(p_sp), p_sp, p)
        v_sp = np.where(np.isfinite(v_sp), v_sp, 0.0)
        g = self.engine.fc.gains
        k_p = np.array([g.pos_p_xy, g.pos_p_xy, g.pos_p_z])
        k_v = np.array([g.vel_p_xy, g.vel_p_xy, g.vel_p_z])
        a = k_v * (v_sp + k_p * (p_sp - p) - v)
        acc_xy, up, down = (self.params[n] for n in ("MPC_ACC_HOR", "MPC_ACC_UP_MAX",
                                                     "MPC_ACC_DOWN_MAX"))
        a = np.clip(a, [-acc_xy, -acc_xy, -up], [acc_xy, acc_xy, down])
        return Brake(p_sp, v_sp, a, self.params["MPC_JERK_AUTO"], acc_xy, up, down)

    def _offboard_lost(self) -> None:
        action = int(self.params["COM_OBL_RC_ACT"])
        self.failsafe = True
        if action in (6, 7):
            self.emit(mav.MAV_SEVERITY_CRITICAL, "Failsafe activated: offboard lost, disarming")
            self.disarm(force=True, reason="offboard-loss failsafe")
            return
        mode = _OFFBOARD_LOSS_ACTIONS[action]
        self.emit(mav.MAV_SEVERITY_CRITICAL, f"Failsafe activated: offboard lost, switching to "
                                             f"{mode.name}")
        self._enter(mode)

    def _auto_disarm(self, landed: bool, dt: float) -> None:
        self._landed_for = self._landed_for + dt if landed else 0.0
        if not landed:
            return
        if self._took_off:
            limit = self.params["COM_DISARM_LAND"]
            if limit >= 0 and self._landed_for >= limit:
                self.disarm(reason="landing")
        else:
            limit = self.params["COM_DISARM_PRFLT"]
            if limit >= 0 and self.engine.t - self._armed_at >= limit:
                self.disarm(reason="auto preflight disarming")

    def _outside_fence(self, p: np.ndarray) -> bool:
        horizontal = self.params["GF_MAX_HOR_DIST"]
        vertical = self.params["GF_MAX_VER_DIST"]
        d = p - self.home
        if horizontal > 0 and math.hypot(float(d[0]), float(d[1])) > horizontal:
            return True
        return bool(vertical > 0 and -float(d[2]) > vertical)

    def _check_fence(self) -> None:
        breached = self._outside_fence(self.engine.sensed_position[0])
        if breached and not self._fence_breached:
            action = int(self.params["GF_ACTION"])
            if action > 0:
                self.emit(mav.MAV_SEVERITY_CRITICAL, "Geofence violated")
            if action == 4:
                self.disarm(force=True, reason="geofence termination")
            elif action in _GEOFENCE_ACTIONS:
                self.failsafe = True
                self._enter(_GEOFENCE_ACTIONS[action])
        self._fence_breached = breached

    def _battery(self, dt: float) -> None:
        self.battery.drain(dt, self.armed)
        level = self.battery.level
        if level > self._battery_warned:
            self.emit(mav.MAV_SEVERITY_CRITICAL if level == CRITICAL else mav.MAV_SEVERITY_WARNING,
                      "Critical battery level" if level == CRITICAL else "Low battery level")
        self._battery_warned = level
