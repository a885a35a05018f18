"""Engine: N vehicles' arrays and the compiled step; the MAVLink server runs it with N = 1."""

from __future__ import annotations

import itertools
import math
import os
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from sitl import layout as L
from sitl.engine.kernel import advance_rows, prime
from sitl.engine.physics import fault_value
from sitl.estimate import IDEAL, EstimateProfile
from sitl.faults import Fault, write_faults
from sitl.fcparams import FCProfile
from sitl.vehicle import Vehicle

Array = npt.NDArray[np.float64]

# Threads pay off only when each gets enough vehicle-steps to cover its start-up (about 50 us).
_PARALLEL_MIN_VEHICLE_STEPS = 20_000
_POOL: ThreadPoolExecutor | None = None


def _pool() -> ThreadPoolExecutor:
    global _POOL  # noqa: PLW0603 - one pool per process, created on first large batch
    if _POOL is None:
        _POOL = ThreadPoolExecutor(max_workers=os.cpu_count() or 1, thread_name_prefix="sitl")
    return _POOL


def fresh_estimator_state(n: int) -> Array:
    """The estimator state E of n vehicles: no error drawn yet, nothing cached (NaN angles)."""
    e = np.zeros((n, L.N_E))
    e[:, L.E_ATT_IN:L.E_ATT_IN + 3] = np.nan
    return e


@dataclass
class SimState:
    """Everything that determines the future: copy it to clone a batch, restore it to rewind."""

    t: float  # s, simulated time
    x: Array  # (N, N_STATE) vehicle state
    mem: Array  # (N, N_MEM) controller memory and outputs
    sp: Array  # (N, N_SP) setpoint
    faults: Array  # (N, N_CH, 4) fault ramps
    gusts: Array  # (N, 3, N_GUST_COMPONENTS, 3) gust shapes
    xe: Array  # (N, N_STATE) the estimate the controller flies on (position, velocity, attitude)
    est: Array  # (N, N_E) the estimator's error processes
    est_p: Array  # (N, N_EP) the estimate profile of each vehicle
    ring: Array  # (N, delay + 1, N_R) the last estimates, for the delayed read-out
    step: int = 0  # physics steps since the start (the ring's clock)

    def copy(self) -> SimState:
        return SimState(self.t, self.x.copy(), self.mem.copy(), self.sp.copy(),
                        self.faults.copy(), self.gusts.copy(), self.xe.copy(), self.est.copy(),
                        self.est_p.copy(), self.ring.copy(), self.step)

    def take(self, rows: npt.ArrayLike) -> SimState:
        """A state of the chosen vehicles only (rows may repeat: cloning one vehicle K times)."""
        idx = np.asarray(rows, dtype=np.intp)
        return SimState(self.t, self.x[idx].copy(), self.mem[idx].copy(), self.sp[idx].copy(),
                        self.faults[idx].copy(), self.gusts[idx].copy(), self.xe[idx].copy(),
                        self.est[idx].copy(), self.est_p[idx].copy(), self.ring[idx].copy(),
                        self.step)


@dataclass
class Engine:
    """The vehicle physics and the fixed flight controller for `n` vehicles.

    Units: SI throughout; positions and velocities in local NED with z = 0 at the ground.
    `position`, `velocity`, `quaternion` are the truth; `estimate_*` what the autopilot
    publishes (its estimator's output, `estimate_time` s when it was valid); the controller
    flies on the estimate. With the `ideal` profile (the default) the estimate is the truth.
    """

    vehicle: Vehicle
    fc: FCProfile
    n: int = 1
    physics_rate_hz: float = 500.0
    threads: int | None = None  # worker threads for large batches; None = one per CPU
    state: SimState = field(init=False)

    def __post_init__(self) -> None:
        if self.n < 1:
            raise ValueError(f"an engine needs at least one vehicle, got n={self.n}")
        if not 50.0 <= self.physics_rate_hz <= 10_000.0:
            raise ValueError(f"physics_rate_hz must lie in [50, 10000], got {self.physics_rate_hz}")
        self._vc = self.vehicle.const()
        self._gains = self.fc.gains
        n = self.n
        self.state = SimState(
            t=0.0,
            x=np.zeros((n, L.N_STATE)),
            mem=np.zeros((n, L.N_MEM)),
            sp=np.full((n, L.N_SP), np.nan),
            faults=np.zeros((n, L.N_CH, 4)),
            gusts=np.zeros((n, 3, L.N_GUST_COMPONENTS, 3)),
            xe=np.zeros((n, L.N_STATE)),
            est=fresh_estimator_state(n),
            est_p=np.tile(IDEAL.row(0, self.dt), (n, 1)),
            ring=np.zeros((n, 1, L.N_R)),
        )
        self.estimates: list[EstimateProfile] = [IDEAL] * n
        for i in range(n):
            write_faults(self.state.faults, self.state.gusts, i, ())
        self.reset_on_ground(np.zeros(3))

    @property
    def dt(self) -> float:
        """Physics step, s."""
        return 1.0 / self.physics_rate_hz

    # ---------------------------------------------------------------- initial conditions
    def _rows(self, rows: npt.ArrayLike | slice | None) -> npt.NDArray[np.intp] | slice:
        return slice(None) if rows is None else (rows if isinstance(rows, slice)
                                                 else np.asarray(rows, dtype=np.intp))

    def _reset(self, position: npt.ArrayLike, yaw: npt.ArrayLike, rotor_speed: float) -> None:
        s = self.state
        p = np.broadcast_to(np.asarray(position, dtype=float), (self.n, 3))
        y = np.broadcast_to(np.asarray(yaw, dtype=float), (self.n,))
        s.x[:] = 0.0
        s.x[:, L.PX:L.PZ + 1] = p
        s.x[:, L.QW] = np.cos(0.5 * y)
        s.x[:, L.QZ] = np.sin(0.5 * y)
        s.x[:, L.ROTOR:L.ROTOR + 4] = rotor_speed
        s.mem[:] = 0.0
        s.mem[:, L.YAW_HOLD] = y
        s.mem[:, L.Q_SP] = s.x[:, L.QW]
        s.mem[:, L.Q_SP + 3] = s.x[:, L.QZ]
        s.sp[:] = np.nan
        self._prime()

    def _prime(self, rows: npt.NDArray[np.intp] | None = None, refill: bool = True) -> None:
        """The estimate of now for `rows` (all by default), their delay rings filled with it;
        `refill`: every other row's ring too (it was resized). Only the primed rows' noise
        streams advance: a vehicle's noise must not depend on which others were set after it."""
        s = self.state
        fresh = np.zeros(self.n, dtype=np.bool_)
        fresh[np.arange(self.n) if rows is None else rows] = True
        s.est[fresh, L.E_NEXT] = s.t
        prime(s.x, s.xe, s.est, s.est_p, s.faults, s.ring, s.t, fresh, refill)

    def reset_on_ground(self, position: npt.ArrayLike, yaw: npt.ArrayLike = 0.0) -> None:
        """All vehicles at rest on the ground, disarmed (z is forced to 0)."""
        p = np.array(np.broadcast_to(np.asarray(position, dtype=float), (self.n, 3)))
        p[:, 2] = 0.0
        self._reset(p, yaw, 0.0)
        self.state.mem[:, L.CONTACT_T] = 1.0  # long settled: the land detector sees landed
        self.state.sp[:, L.ARMED] = 0.0
        self.state.sp[:, L.IDLE] = 0.0

    def reset_hover(self, position: npt.ArrayLike, yaw: npt.ArrayLike = 0.0) -> None:
        """All vehicles armed in hover at `position` (m, NED), rotors at the healthy hover speed."""
        hover_speed = self.vehicle.rotor_speed_max * math.sqrt(self.vehicle.hover_thrust)
        self._reset(position, yaw, hover_speed)
        s = self.state
        s.mem[:, L.THRUST_SP] = self.vehicle.hover_thrust
        s.mem[:, L.MOTOR_CMD:L.MOTOR_CMD + 4] = self.vehicle.hover_thrust
        s.sp[:, L.POS_SP:L.POS_SP + 3] = s.x[:, L.PX:L.PZ + 1]
        s.sp[:, L.YAW_SP] = s.mem[:, L.YAW_HOLD]
        s.sp[:, L.ARMED] = 1.0
        s.sp[:, L.IDLE] = 0.0

    # ---------------------------------------------------------------- the estimate
    def set_estimate(self, profile: EstimateProfile, rows: npt.ArrayLike | None = None,
                     seed: int | npt.ArrayLike = 0) -> None:
        """Fly the chosen vehicles (all by default) on estimates of `profile`; `seed` (one, or
        one per row) draws the noise stream, the starting errors and the origin offset."""
        idx = np.arange(self.n) if rows is None else np.atleast_1d(np.asarray(rows, dtype=np.intp))
        seeds = np.broadcast_to(np.asarray(seed, dtype=np.int64), idx.shape)
        s = self.state
        for i, sd in zip(idx, seeds, strict=True):
            s.est_p[i] = profile.row(int(sd), self.dt)
            s.est[i] = fresh_estimator_state(1)[0]
            s.est[i, L.E_GM:L.E_GM + 9] = profile.initial_errors(int(sd))
            self.estimates[int(i)] = profile
        need = int(s.est_p[:, L.EP_DELAY].max()) + 1
        resized = need != s.ring.shape[1]
        if resized:
            s.ring = np.zeros((self.n, need, L.N_R))
        self._prime(idx, refill=resized)

    @property
    def estimating(self) -> bool:
        """Some vehicle's estimate differs from its truth (noise, offsets, delay, sensor faults)."""
        s = self.state
        p = s.est_p
        if (p[:, L.EP_ON].any() or p[:, L.EP_DELAY].any()
                or p[:, L.EP_ORIGIN:L.EP_OFFSET + 3].any()):
            return True
        sensor = s.faults[:, list(L.SENSOR_CHANNELS)]
        return bool(sensor[..., L.START].any() or sensor[..., L.TARGET].any())

    # ---------------------------------------------------------------- faults
    def set_faults(self, faults: Sequence[Fault], rows: npt.ArrayLike | None = None) -> None:
        """Replace the faults of the chosen vehicles (all by default); times are absolute."""
        idx = range(self.n) if rows is None else np.atleast_1d(np.asarray(rows, dtype=np.intp))
        for i in idx:
            write_faults(self.state.faults, self.state.gusts, int(i), faults)

    def set_channel(self, channel: int, value: float, ramp_s: float = 0.0,
                    rows: npt.ArrayLike | None = None) -> None:
        """From now, ramp one fault channel from its current value to `value` over `ramp_s`."""
        idx = range(self.n) if rows is None else np.atleast_1d(np.asarray(rows, dtype=np.intp))
        s = self.state
        for i in idx:
            now = fault_value(s.faults, int(i), channel, s.t)
            s.faults[i, channel] = (now, value, s.t, max(0.0, ramp_s))

    def channel(self, channel: int, i: int = 0) -> float:
        """The current value of a fault channel of vehicle i."""
        return float(fault_value(self.state.faults, i, channel, self.state.t))

    # ---------------------------------------------------------------- setpoints
    def set_setpoint(self, position: npt.ArrayLike | None = None,
                     velocity: npt.ArrayLike | None = None,
                     acceleration: npt.ArrayLike | None = None,
                     yaw: npt.ArrayLike | None = None, yaw_rate: npt.ArrayLike | None = None,
                     rows: npt.ArrayLike | slice | None = None) -> None:
        """PX4-style setpoint: NaN or None = not given; velocity is feed-forward to a position."""
        r = self._rows(rows)
        sp = self.state.sp
        for col, value, width in ((L.POS_SP, position, 3), (L.VEL_SP, velocity, 3),
                                  (L.ACC_SP, acceleration, 3), (L.YAW_SP, yaw, 1),
                                  (L.YAWRATE_SP, yaw_rate, 1)):
            # assign through the index (a fancy-indexed view would be a copy)
            if width == 3:
                sp[r, col:col + 3] = np.nan if value is None else value
            else:
                sp[r, col] = np.nan if value is None else value

    def set_armed(self, armed: bool, idle: bool = False,
                  rows: npt.ArrayLike | slice | None = None) -> None:
        r = self._rows(rows)
        self.state.sp[r, L.ARMED] = 1.0 if armed else 0.0
        self.state.sp[r, L.IDLE] = 1.0 if idle else 0.0

    # ---------------------------------------------------------------- stepping
    def warm_up(self) -> None:
        """Compile (or load from numba's cache) the kernels now, leaving the state untouched."""
        saved = self.state.copy()
        self.advance(1)
        self.state = saved

    def advance(self, n_steps: int = 1) -> None:
        """Run the controller and physics for n_steps physics steps (all vehicles)."""
        if n_steps <= 0:
            return
        s = self.state
        estimating = self.estimating
        delaying = s.ring.shape[1] > 1
        args = (s.x, s.xe if estimating else s.x, s.mem, s.sp, s.faults, s.gusts, s.est,
                s.est_p, s.ring, self._vc, self._gains, s.t, s.step, self.dt, n_steps)
        flags = (estimating, delaying)
        workers = min(self.threads or os.cpu_count() or 1, self.n)
        if workers > 1 and self.n * n_steps >= _PARALLEL_MIN_VEHICLE_STEPS:
            bounds = np.linspace(0, self.n, workers + 1).astype(int)
            jobs = [_pool().submit(advance_rows, *args, int(a), int(b), *flags)
                    for a, b in itertools.pairwise(bounds)]
            for job in jobs:
                job.result()
        else:
            advance_rows(*args, 0, self.n, *flags)
        if not estimating:  # keep the estimate current for the read-outs: it is the truth
            s.xe[:] = s.x
        s.t += n_steps * self.dt
        s.step += n_steps

    # ---------------------------------------------------------------- read-outs (views)
    @property
    def t(self) -> float:
        return self.state.t

    @property
    def position(self) -> Array:
        """(N, 3) m, NED."""
        return self.state.x[:, L.PX:L.PZ + 1]

    @property
    def velocity(self) -> Array:
        """(N, 3) m/s, NED."""
        return self.state.x[:, L.VX:L.VZ + 1]

    @property
    def quaternion(self) -> Array:
        """(N, 4) body -> NED, [w, x, y, z]."""
        return self.state.x[:, L.QW:L.QZ + 1]

    @property
    def body_rates(self) -> Array:
        """(N, 3) rad/s, FRD."""
        return self.state.x[:, L.WX:L.WZ + 1]

    @property
    def rotor_speeds(self) -> Array:
        """(N, 4) rad/s, PX4 motor order."""
        return self.state.x[:, L.ROTOR:L.ROTOR + 4]

    @property
    def acceleration(self) -> Array:
        """(N, 3) m/s^2, NED, kinematic acceleration over the last step."""
        return self.state.mem[:, L.ACC:L.ACC + 3]

    @property
    def motor_commands(self) -> Array:
        """(N, 4) mixer output, fraction of maximum thrust."""
        return self.state.mem[:, L.MOTOR_CMD:L.MOTOR_CMD + 4]

    @property
    def thrust_setpoint(self) -> Array:
        """(N,) collective thrust setpoint, fraction of the vehicle's maximum thrust."""
        return self.state.mem[:, L.THRUST_SP]

    @property
    def attitude_setpoint(self) -> Array:
        """(N, 4) commanded attitude quaternion (after any attitude fault)."""
        return self.state.mem[:, L.Q_SP:L.Q_SP + 4]

    @property
    def contact_time(self) -> Array:
        """(N,) s of continuous rest on the ground (0 while airborne)."""
        return self.state.mem[:, L.CONTACT_T]

    @property
    def origin(self) -> Array:
        """(N, 3) m, NED: where each vehicle's local origin lies from the true one (its
        estimate's first fix); the truth in the local frame is position + origin."""
        return self.state.est_p[:, L.EP_ORIGIN:L.EP_ORIGIN + 3]

    @property
    def sensed_position(self) -> Array:
        """(N, 3) m, NED: the estimate the controller flies on now (no output delay)."""
        return self.state.xe[:, L.PX:L.PZ + 1]

    @property
    def sensed_velocity(self) -> Array:
        return self.state.xe[:, L.VX:L.VZ + 1]

    @property
    def sensed_quaternion(self) -> Array:
        return self.state.xe[:, L.QW:L.QZ + 1]

    def _published(self) -> Array:
        """(N, N_R) the estimate as it leaves the vehicle: valid `delay` physics steps ago."""
        s = self.state
        slots = (s.step - s.est_p[:, L.EP_DELAY].astype(np.intp)) % s.ring.shape[1]
        out: Array = s.ring[np.arange(self.n), slots]
        return out

    @property
    def estimate_position(self) -> Array:
        """(N, 3) m, NED: the published estimate (what telemetry and a companion receive)."""
        if self.state.ring.shape[1] > 1:
            return self._published()[:, L.R_P:L.R_P + 3]
        return self.sensed_position

    @property
    def estimate_velocity(self) -> Array:
        if self.state.ring.shape[1] > 1:
            return self._published()[:, L.R_V:L.R_V + 3]
        return self.sensed_velocity

    @property
    def estimate_quaternion(self) -> Array:
        if self.state.ring.shape[1] > 1:
            return self._published()[:, L.R_Q:L.R_Q + 4]
        return self.sensed_quaternion

    @property
    def estimate_time(self) -> Array:
        """(N,) s: the simulated time at which each vehicle's published estimate was valid."""
        if self.state.ring.shape[1] > 1:
            return self._published()[:, L.R_T]
        return np.full(self.n, self.state.t)

    def euler(self) -> Array:
        """(N, 3) roll, pitch, yaw (rad, ZYX)."""
        return quat_to_euler(self.quaternion)


def quat_to_euler(q: Array) -> Array:
    """(..., 4) quaternions -> (..., 3) roll, pitch, yaw (rad, ZYX as PX4's Eulerf)."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.stack([roll, pitch, yaw], axis=-1)
