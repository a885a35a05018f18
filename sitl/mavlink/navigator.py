"""Setpoint generators of PX4's automatic modes: hold, takeoff, land and return."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

Vec = npt.NDArray[np.float64]
NAN3 = (math.nan, math.nan, math.nan)


@dataclass(frozen=True)
class Setpoint:
    """What the flight controller is asked to track; NaN = not given (PX4 per-axis semantics)."""

    position: tuple[float, float, float] = NAN3  # m, NED
    velocity: tuple[float, float, float] = NAN3  # m/s
    acceleration: tuple[float, float, float] = NAN3  # m/s^2
    yaw: float = math.nan  # rad
    yaw_rate: float = math.nan  # rad/s

    def wants_climb(self, z: float) -> bool:
        """Does it ask a landed vehicle to leave the ground? (z: current down position, m)."""
        pz, vz, az = self.position[2], self.velocity[2], self.acceleration[2]
        return ((math.isfinite(pz) and pz < z - 0.1) or (math.isfinite(vz) and vz < -0.1)
                or (math.isfinite(az) and az < -0.5))


def _tuple(v: Vec) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


@dataclass
class Brake:
    """PX4's takeover of an automatic mode from Offboard, up to rest.

    FlightTaskAuto::activate resets its jerk-limited trajectory to the last setpoint: the
    position and velocity sent and the acceleration the position controller made of them; from
    there it brakes, per axis at MPC_JERK_AUTO within MPC_ACC_HOR, MPC_ACC_UP_MAX and
    MPC_ACC_DOWN_MAX, and only then flies to the mode's own target. Measured on PX4 SIH
    (2026-12-18, docs/px4.md): Hold entered after a setpoint of 1 m/s upwards went on up to
    2.0 m/s and rose 2.8 m above it before it turned back; with a = -3 m/s^2 at the switch this
    braking gives 2.1 m/s and 2.7 m. An axis taken over at rest stays at rest while its
    acceleration ramps out (a simplification: PX4's would move it a little).
    """

    p: Vec  # m, NED: the trajectory's state, from the last setpoint on
    v: Vec  # m/s
    a: Vec  # m/s^2
    jerk: float  # m/s^3
    acc_xy: float  # m/s^2, each horizontal axis
    acc_up: float
    acc_down: float
    done: bool = False

    def step(self, dt: float) -> Setpoint:
        """The trajectory `dt` s on; done once every axis is at rest."""
        up = np.array([self.acc_xy, self.acc_xy, self.acc_up])  # limits on -a (NED)
        down = np.array([self.acc_xy, self.acc_xy, self.acc_down])  # and on +a
        # the acceleration that brings v to rest as the jerk limit ramps it to zero
        limit = np.where(self.v > 0, up, down)
        stop = -np.sign(self.v) * np.minimum(limit, np.sqrt(2.0 * self.jerk * np.abs(self.v)))
        self.a = self.a + np.clip(stop - self.a, -self.jerk * dt, self.jerk * dt)
        self.a = np.clip(self.a, -up, down)
        v_next = self.v + self.a * dt
        crossed = np.sign(v_next) != np.sign(self.v)  # rest reached within the step
        self.p = self.p + 0.5 * (self.v + np.where(crossed, 0.0, v_next)) * dt
        self.v = np.where(crossed, 0.0, v_next)
        self.a = np.where(crossed & (np.abs(self.a) <= self.jerk * dt * 2), 0.0, self.a)
        self.done = bool((self.v == 0.0).all() and (np.abs(self.a) <= self.jerk * dt * 2).all())
        return Setpoint(_tuple(self.p), _tuple(self.v), _tuple(self.a))


@dataclass
class Hold:
    """AUTO_LOITER: stay at the point where the mode was entered."""

    target: tuple[float, float, float]
    yaw: float
    done: bool = False

    def step(self, t: float, position: Vec, dt: float) -> Setpoint:
        return Setpoint(self.target, (0.0, 0.0, 0.0), yaw=self.yaw)


@dataclass
class Takeoff:
    """AUTO_TAKEOFF: climb at `speed` (m/s) to `altitude` (m above home), then done (-> Hold)."""

    start: tuple[float, float, float]
    home_z: float
    altitude: float
    speed: float
    yaw: float
    done: bool = False
    _z_sp: float = field(init=False)

    def __post_init__(self) -> None:
        self._z_sp = self.start[2]

    @property
    def target(self) -> tuple[float, float, float]:
        return (self.start[0], self.start[1], self.home_z - self.altitude)

    def step(self, t: float, position: Vec, dt: float) -> Setpoint:
        goal = self.target[2]
        self._z_sp = max(goal, self._z_sp - self.speed * dt)  # NED: up is negative
        climbing = self._z_sp > goal
        if not climbing and abs(position[2] - goal) < 0.1 * max(1.0, self.altitude):
            self.done = True
        return Setpoint((self.start[0], self.start[1], self._z_sp),
                        (0.0, 0.0, -self.speed if climbing else 0.0), yaw=self.yaw)


@dataclass
class Land:
    """AUTO_LAND: hold the horizontal position, descend fast high up and slowly near the ground."""

    xy: tuple[float, float]
    home_z: float
    slow_below: float  # m above home (MPC_LAND_ALT1)
    slow_speed: float  # m/s (MPC_LAND_SPEED)
    fast_speed: float  # m/s (MPC_Z_VEL_MAX_DN)
    yaw: float
    done: bool = False

    def step(self, t: float, position: Vec, dt: float) -> Setpoint:
        height = self.home_z - float(position[2])
        v = self.fast_speed if height > self.slow_below else self.slow_speed
        return Setpoint((self.xy[0], self.xy[1], math.nan), (0.0, 0.0, v), yaw=self.yaw)


@dataclass
class Return:
    """AUTO_RTL: climb to the return altitude, fly home at cruise speed, land there."""

    start: tuple[float, float, float]
    home: tuple[float, float, float]
    return_alt: float  # m above home
    climb_speed: float
    cruise_speed: float
    accept_radius: float
    land: Land
    yaw: float
    phase: str = "climb"
    done: bool = False
    _carrot: Vec = field(init=False)
    _goal_z: float = field(init=False)

    def __post_init__(self) -> None:
        self._carrot = np.array(self.start, dtype=float)
        self._goal_z = min(self.start[2], self.home[2] - self.return_alt)  # never descend to it

    def step(self, t: float, position: Vec, dt: float) -> Setpoint:
        if self.phase == "climb":
            goal_z = self._goal_z
            self._carrot[2] = max(goal_z, self._carrot[2] - self.climb_speed * dt)
            if self._carrot[2] <= goal_z and abs(position[2] - goal_z) < 0.5:
                self.phase = "cruise"
            else:
                return Setpoint(_tuple(self._carrot), (0.0, 0.0, 0.0), yaw=self.yaw)
        if self.phase == "cruise":
            to_home = np.array([self.home[0], self.home[1]]) - self._carrot[:2]
            dist = float(np.hypot(*to_home))
            step = self.cruise_speed * dt
            vel = (0.0, 0.0, 0.0)
            if dist > step:
                direction = to_home / dist
                self._carrot[:2] += direction * step
                vel = (float(direction[0] * self.cruise_speed),
                       float(direction[1] * self.cruise_speed), 0.0)
            else:
                self._carrot[:2] = self.home[:2]
                if float(np.hypot(*(position[:2] - self._carrot[:2]))) < self.accept_radius:
                    self.phase = "land"
                    self.land.xy = (self.home[0], self.home[1])
            if self.phase == "cruise":
                return Setpoint(_tuple(self._carrot), vel, yaw=self.yaw)
        return self.land.step(t, position, dt)


Task = Hold | Takeoff | Land | Return
