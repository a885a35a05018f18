"""Batch mode: N vehicles fly N references (or a closed-loop steering callback) at once.

The same engine as the MAVLink server. The setpoint changes once per setpoint period Δ
(1 / setpoint_rate_hz, the paper's step k) and is held over the physics steps in between.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from sitl import layout as L
from sitl.engine import Engine
from sitl.faults import Fault
from sitl.fcparams import FCProfile, load_fc
from sitl.vehicle import Vehicle, load_vehicle

Array = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Setpoints:
    """Position+velocity(+acceleration) setpoints for all N vehicles; None = not given."""

    position: npt.ArrayLike | None = None  # (N, 3) or (3,), m, NED
    velocity: npt.ArrayLike | None = None  # (N, 3) or (3,), m/s, feed-forward to the position
    acceleration: npt.ArrayLike | None = None  # m/s^2, feed-forward
    yaw: npt.ArrayLike | None = None  # (N,) or scalar, rad


# Open loop: the setpoint for time t (s). Closed loop: the setpoint for step k from the engine
# as it stands at t_k (read positions, velocities, or clone its state to look ahead).
Reference = Callable[[float], Setpoints]
Steer = Callable[[int, Engine], Setpoints]


@dataclass(frozen=True)
class History:
    """States sampled at every setpoint step; index k is time t[k] (K+1 samples)."""

    t: Array  # (K+1,) s
    position: Array  # (K+1, N, 3) m
    velocity: Array  # (K+1, N, 3) m/s
    acceleration: Array  # (K+1, N, 3) m/s^2, over the physics step before t[k]
    quaternion: Array  # (K+1, N, 4)
    body_rates: Array  # (K+1, N, 3) rad/s
    motor_commands: Array  # (K+1, N, 4) fraction of maximum thrust
    setpoint_position: Array  # (K, N, 3) the setpoint held over [t[k], t[k+1])
    setpoint_velocity: Array  # (K, N, 3)
    # the estimate of the state at t[k] (what the vehicle's estimator said about that time, its
    # output delay aside): the truth under the ideal profile
    estimate_position: Array | None = None  # (K+1, N, 3) m
    estimate_velocity: Array | None = None  # (K+1, N, 3) m/s
    estimate_quaternion: Array | None = None  # (K+1, N, 4)

    @property
    def dt(self) -> float:
        return float(self.t[1] - self.t[0]) if self.t.size > 1 else 0.0


def substeps(engine: Engine, setpoint_rate_hz: float) -> int:
    """Physics steps per setpoint period; the rates must divide exactly for repeatable runs."""
    ratio = engine.physics_rate_hz / setpoint_rate_hz
    n = round(ratio)
    if n < 1 or abs(ratio - n) > 1e-9:
        raise ValueError(f"setpoint rate {setpoint_rate_hz} Hz must divide the physics rate "
                         f"{engine.physics_rate_hz} Hz (for example 20, 25, 50 or 100 Hz at 500 Hz)")
    return n


def fly(engine: Engine, steer: Steer | None = None, *, reference: Reference | None = None,
        duration_s: float, setpoint_rate_hz: float = 20.0, lead_steps: int = 1) -> History:
    """Fly every vehicle of `engine` for duration_s seconds and return the sampled history.

    Give either `steer` (closed loop, called at every step) or `reference` (open loop). With a
    reference, the setpoint held over [t_k, t_k+1) is reference(t_k + lead_steps * Δ): the
    paper's controller tracks x_τ(k+1) from x(k).
    """
    if (steer is None) == (reference is None):
        raise ValueError("give exactly one of steer (closed loop) or reference (open loop)")
    n_sub = substeps(engine, setpoint_rate_hz)
    period = n_sub * engine.dt
    k_steps = round(duration_s / period)
    if k_steps < 1:
        raise ValueError(f"duration_s={duration_s} is shorter than one setpoint period ({period} s)")
    n = engine.n
    shape = (k_steps + 1, n)
    t = np.empty(k_steps + 1)
    pos, vel, acc = np.empty((*shape, 3)), np.empty((*shape, 3)), np.empty((*shape, 3))
    quat, rates, motors = np.empty((*shape, 4)), np.empty((*shape, 3)), np.empty((*shape, 4))
    sp_pos, sp_vel = np.empty((k_steps, n, 3)), np.empty((k_steps, n, 3))
    e_pos, e_vel, e_quat = np.empty((*shape, 3)), np.empty((*shape, 3)), np.empty((*shape, 4))
    t0 = engine.t

    def record(k: int) -> None:
        t[k] = engine.t
        pos[k], vel[k], acc[k] = engine.position, engine.velocity, engine.acceleration
        quat[k], rates[k], motors[k] = engine.quaternion, engine.body_rates, engine.motor_commands
        e_pos[k], e_vel[k], e_quat[k] = (engine.sensed_position, engine.sensed_velocity,
                                         engine.sensed_quaternion)

    record(0)
    for k in range(k_steps):
        if reference is not None:
            sp = reference(t0 + (k + lead_steps) * period)
        elif steer is not None:
            sp = steer(k, engine)
        engine.set_setpoint(position=sp.position, velocity=sp.velocity,
                            acceleration=sp.acceleration, yaw=sp.yaw)
        sp_pos[k] = engine.state.sp[:, L.POS_SP:L.POS_SP + 3]
        sp_vel[k] = engine.state.sp[:, L.VEL_SP:L.VEL_SP + 3]
        engine.advance(n_sub)
        record(k + 1)
    return History(t, pos, vel, acc, quat, rates, motors, sp_pos, sp_vel, e_pos, e_vel, e_quat)


def make_engine(faults: Sequence[Sequence[Fault]], *, vehicle: Vehicle | str = "hummingbird",
                fc: FCProfile | str = "pd", start: npt.ArrayLike = (0.0, 0.0, -1.0),
                yaw: npt.ArrayLike = 0.0, physics_rate_hz: float = 500.0) -> Engine:
    """An engine with one vehicle per fault list, all armed in hover at `start` (m, NED)."""
    v = load_vehicle(vehicle) if isinstance(vehicle, str) else vehicle
    f = load_fc(fc) if isinstance(fc, str) else fc
    engine = Engine(v, f, n=len(faults), physics_rate_hz=physics_rate_hz)
    engine.reset_hover(np.broadcast_to(np.asarray(start, dtype=float), (engine.n, 3)), yaw)
    for i, fault_list in enumerate(faults):
        engine.set_faults(fault_list, rows=[i])
    return engine
