"""The fixed flight controller: PX4's multicopter cascade, for one vehicle of the batch.

`controller()` runs the stages in PX4's order, each a function named after its PX4 counterpart:

    position_stage     PositionControl::_positionControl   position P + velocity feed-forward
    velocity_stage     PositionControl::_velocityControl   velocity PID -> acceleration setpoint
    thrust_vector      PositionControl::_accelerationControl with ControlMath::limitTilt
    yaw_setpoint       the setpoint's yaw, or its yawspeed integrated and fed forward, or held
    attitude_setpoint  ControlMath::bodyzToAttitude, then the commanded-angle faults
    attitude_stage     AttitudeControl::update             quaternion-error P -> rate setpoint
    rate_stage         RateControl::update                 rate PID -> torque setpoint
    mix                control allocation (sitl/engine/mixer.py)

A profile without integrators is the paper's PD controller. The attitude-setpoint faults (roll
and pitch bias) act in attitude_setpoint, where the commanded angles are formed. Vectors pass
between the stages as tuples of their NED (or FRD body) components: numba keeps them in
registers, where array slices would be reference counted in the threaded stepping loop.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from numba import njit

from sitl import layout as L
from sitl.engine.jit import stepping
from sitl.engine.mixer import mix
from sitl.engine.quat import euler_to_quat, qmul, yaw_of
from sitl.fcparams import FCGains
from sitl.vehicle import VehicleConst

_EPS = 1e-9

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]


@njit(cache=True, inline="always")
def _clamp(x: float, lim: float) -> float:
    return min(lim, max(-lim, x))


@njit(cache=True, inline="always")
def _velocity_sp(p_sp: float, v_ff: float, p: float, kp: float) -> float:
    if math.isfinite(p_sp):
        return kp * (p_sp - p) + (v_ff if math.isfinite(v_ff) else 0.0)
    return v_ff  # NaN stays NaN: no velocity control on this axis


@njit(cache=True, inline="always")
def position_stage(pos_sp: Vec3, vel_ff: Vec3, pos: Vec3, G: FCGains) -> Vec3:
    """Velocity setpoint (m/s, NED) from the position setpoint and its velocity feed-forward.

    Per axis v_sp = K_p (p_sp - p) + v_ff (PX4 MPC_XY_P / MPC_Z_P); an axis without a position
    setpoint takes the velocity setpoint as given, and NaN there means no velocity control either.
    The horizontal setpoint is limited along its norm (MPC_XY_VEL_MAX), so that a far target does
    not bend the path towards the diagonal; down and up have their own limits (MPC_Z_VEL_MAX_DN,
    MPC_Z_VEL_MAX_UP). (PX4's ControlMath::constrainXY also gives the position part priority
    over the feed-forward within the limit; here their sum is scaled.)
    """
    vsx = _velocity_sp(pos_sp[0], vel_ff[0], pos[0], G.pos_p_xy)
    vsy = _velocity_sp(pos_sp[1], vel_ff[1], pos[1], G.pos_p_xy)
    vsz = _velocity_sp(pos_sp[2], vel_ff[2], pos[2], G.pos_p_z)
    if math.isfinite(vsx) and math.isfinite(vsy):
        h = math.hypot(vsx, vsy)
        if h > G.vel_max_xy:
            vsx *= G.vel_max_xy / h
            vsy *= G.vel_max_xy / h
    else:  # a NaN axis stays uncontrolled; clamping it would invent a setpoint
        vsx = _clamp(vsx, G.vel_max_xy) if math.isfinite(vsx) else vsx
        vsy = _clamp(vsy, G.vel_max_xy) if math.isfinite(vsy) else vsy
    vsz = min(G.vel_max_down, max(-G.vel_max_up, vsz)) if math.isfinite(vsz) else vsz
    return vsx, vsy, vsz


@njit(cache=True, inline="always")
def _velocity_pid(v_sp: float, v: float, vel_dot: float, a_ff: float, integral: float,
                  kp: float, ki: float, kd: float, lim: float,
                  dt: float) -> tuple[float, float]:
    a_ff = a_ff if math.isfinite(a_ff) else 0.0
    if not math.isfinite(v_sp):
        return a_ff, 0.0  # the axis is not velocity controlled: its integrator starts afresh
    e = v_sp - v
    integral = _clamp(integral + ki * e * dt, lim)
    return kp * e + integral - kd * vel_dot + a_ff, integral


@njit(cache=True, inline="always")
def velocity_stage(vel_sp: Vec3, vel: Vec3, vel_dot: Vec3, acc_ff: Vec3, vel_int: Vec3,
                   G: FCGains, dt: float) -> tuple[Vec3, Vec3]:
    """Acceleration setpoint (m/s^2, NED) and the new velocity integrators (m/s^2).

    Per axis a_sp = K_p e + I - K_d dv/dt + a_ff with e = v_sp - v (MPC_XY_VEL_P/I/D_ACC,
    MPC_Z_VEL_P/I/D_ACC, gains in acceleration units). The derivative acts on the measured
    acceleration vel_dot (PX4's vel_dot), not on the error, so a setpoint step gives no kick.
    I integrates K_i e dt and is clamped to +-vel_i_lim (PX4 bounds it through the thrust
    saturation instead); an axis whose velocity setpoint is NaN passes a_ff (0 if NaN) through
    and resets its integrator.
    """
    ax, ix = _velocity_pid(vel_sp[0], vel[0], vel_dot[0], acc_ff[0], vel_int[0], G.vel_p_xy,
                           G.vel_i_xy, G.vel_d_xy, G.vel_i_lim_xy, dt)
    ay, iy = _velocity_pid(vel_sp[1], vel[1], vel_dot[1], acc_ff[1], vel_int[1], G.vel_p_xy,
                           G.vel_i_xy, G.vel_d_xy, G.vel_i_lim_xy, dt)
    az, iz = _velocity_pid(vel_sp[2], vel[2], vel_dot[2], acc_ff[2], vel_int[2], G.vel_p_z,
                           G.vel_i_z, G.vel_d_z, G.vel_i_lim_z, dt)
    return (ax, ay, az), (ix, iy, iz)


@njit(cache=True, inline="always")
def limit_tilt(body_z: Vec3, tilt_max: float) -> Vec3:
    """The unit vector body_z (NED) tilted from the vertical by at most tilt_max (rad), keeping
    its horizontal direction (ControlMath::limitTilt)."""
    bx, by, bz = body_z
    cos_max = math.cos(tilt_max)
    if bz < cos_max:
        h = math.hypot(bx, by)
        s = math.sin(tilt_max) / max(h, _EPS)
        bx, by, bz = bx * s, by * s, cos_max
    return bx, by, bz


@njit(cache=True, inline="always")
def thrust_vector(acc_sp: Vec3, V: VehicleConst, G: FCGains) -> tuple[Vec3, float]:
    """Body z axis setpoint (unit, NED, the FRD z axis: thrust acts along -body_z) and the
    collective thrust (N) for an acceleration setpoint (m/s^2, NED).

    As PX4's _accelerationControl: the direction is (-a_x, -a_y, g) normalised, with g rather
    than g - a_z so that the tilt does not depend on the vertical demand (near free fall the
    vertical part would vanish and the direction turn horizontal), then limited to the tilt
    MPC_TILTMAX_AIR;
    the magnitude is chosen so that the vertical component delivers the vertical demand,
    m (g - a_z) / body_z_z, within MPC_THR_MIN..MPC_THR_MAX of the four rotors' maximum.
    """
    g = V.gravity
    bx, by, bz = -acc_sp[0], -acc_sp[1], g
    n = math.sqrt(bx * bx + by * by + bz * bz)
    bx, by, bz = limit_tilt((bx / n, by / n, bz / n), G.tilt_max)
    thrust_up = V.mass * (g - acc_sp[2]) / bz  # N along -body_z
    t_min = G.thrust_min * 4.0 * V.thrust_max
    t_max = G.thrust_max * 4.0 * V.thrust_max
    return (bx, by, bz), min(t_max, max(t_min, thrust_up))


@njit(cache=True, inline="always")
def yaw_setpoint(yaw_sp: float, yawrate_sp: float, yaw_hold: float,
                 dt: float) -> tuple[float, float, float]:
    """The yaw to fly (rad), the yaw-rate feed-forward (rad/s) and the new held yaw (rad).

    An absolute yaw setpoint wins and is held; else a yaw-rate setpoint moves the held yaw
    (wrapped to (-pi, pi]) and feeds forward to the rate loop; else the held yaw stays.
    """
    yawrate_ff = 0.0
    if math.isfinite(yaw_sp):
        yaw_hold = yaw_sp
    else:
        if math.isfinite(yawrate_sp):
            yawrate_ff = yawrate_sp
            y = yaw_hold + yawrate_sp * dt
            yaw_hold = math.atan2(math.sin(y), math.cos(y))  # wrap to (-pi, pi]
        yaw_sp = yaw_hold
    return yaw_sp, yawrate_ff, yaw_hold


@njit(cache=True, inline="always")
def attitude_setpoint(body_z: Vec3, yaw_sp: float, roll_bias: float, pitch_bias: float) -> Quat:
    """Attitude setpoint quaternion (body -> NED) for a body z axis (unit, NED) and a yaw (rad).

    ControlMath::bodyzToAttitude: x_b = y_C x z_b with y_C = (-sin yaw, cos yaw, 0), normalised,
    y_b = z_b x x_b. The roll and pitch bias faults (rad) are added to the commanded Euler
    angles, where a miscalibrated or faulty attitude command would act.
    """
    bx, by, bz = body_z
    cyaw, syaw = math.cos(yaw_sp), math.sin(yaw_sp)
    xbx = cyaw * bz
    xby = syaw * bz
    xbz = -syaw * by - cyaw * bx
    nx = math.sqrt(xbx * xbx + xby * xby + xbz * xbz)
    xbx, xby, xbz = xbx / nx, xby / nx, xbz / nx
    # y_b = z_b x x_b; only the entries needed for the Euler angles are formed
    ybz = bx * xby - by * xbx
    roll_sp = math.atan2(ybz, bz) + roll_bias
    pitch_sp = math.asin(min(1.0, max(-1.0, -xbz))) + pitch_bias
    return euler_to_quat(roll_sp, pitch_sp, math.atan2(xby, xbx))


@njit(cache=True, inline="always")
def attitude_stage(q: Quat, q_sp: Quat, yawrate_ff: float, G: FCGains) -> Vec3:
    """Body-rate setpoint (rad/s, FRD) from the attitude q and its setpoint q_sp (body -> NED).

    As PX4's AttitudeControl: the error quaternion q_e = q^-1 q_sp, taken the short way round
    (the sign of its scalar part), gives the rate 2 sign(q_e,w) q_e,xyz times the attitude P
    gains (MC_ROLL_P, MC_PITCH_P, MC_YAW_P); the yaw-rate feed-forward is added and each axis is
    clamped to its rate limit (MC_ROLLRATE_MAX, MC_PITCHRATE_MAX, MC_YAWRATE_MAX). PX4's
    reduced-attitude step (MC_YAW_WEIGHT, roll and pitch before yaw) is not modelled.
    """
    ew, ex, ey, ez = qmul(q[0], -q[1], -q[2], -q[3], q_sp[0], q_sp[1], q_sp[2], q_sp[3])
    sign = 1.0 if ew >= 0.0 else -1.0
    r_roll = _clamp(2.0 * sign * ex * G.att_p_roll, G.rate_max_roll)
    r_pitch = _clamp(2.0 * sign * ey * G.att_p_pitch, G.rate_max_pitch)
    r_yaw = _clamp(2.0 * sign * ez * G.att_p_yaw + yawrate_ff, G.rate_max_yaw)
    return r_roll, r_pitch, r_yaw


@njit(cache=True, inline="always")
def rate_stage(rate_sp: Vec3, rate: Vec3, rate_dot: Vec3, rate_int: Vec3, V: VehicleConst,
               G: FCGains, dt: float) -> tuple[Vec3, Vec3]:
    """Torque setpoint (N m, FRD) and the new rate integrators (rad/s^2).

    As PX4's RateControl, per axis: angular acceleration K_p e + I - K_d dw/dt with
    e = w_sp - w (MC_*RATE_P/I/D, gains in angular-acceleration units so that a profile fits
    any vehicle), the derivative on the measured rate_dot so that setpoint steps give no kick,
    I integrating K_i e dt clamped to +-rate_i_lim; times the inertia gives the torque.
    """
    e0, e1, e2 = rate_sp[0] - rate[0], rate_sp[1] - rate[1], rate_sp[2] - rate[2]
    i0 = _clamp(rate_int[0] + G.rate_i_roll * e0 * dt, G.rate_i_lim_roll)
    i1 = _clamp(rate_int[1] + G.rate_i_pitch * e1 * dt, G.rate_i_lim_pitch)
    i2 = _clamp(rate_int[2] + G.rate_i_yaw * e2 * dt, G.rate_i_lim_yaw)
    alpha_x = G.rate_p_roll * e0 + i0 - G.rate_d_roll * rate_dot[0]
    alpha_y = G.rate_p_pitch * e1 + i1 - G.rate_d_pitch * rate_dot[1]
    alpha_z = G.rate_p_yaw * e2 + i2 - G.rate_d_yaw * rate_dot[2]
    return (V.jxx * alpha_x, V.jyy * alpha_y, V.jzz * alpha_z), (i0, i1, i2)


@stepping
def reset_memory(M: npt.NDArray[np.float64], i: int, yaw: float) -> None:
    for k in range(3):
        M[i, L.VEL_INT + k] = 0.0
        M[i, L.RATE_INT + k] = 0.0
    M[i, L.YAW_HOLD] = yaw


@njit(cache=True, inline="always")
def _store3(M: npt.NDArray[np.float64], i: int, col: int, v: Vec3) -> None:
    M[i, col], M[i, col + 1], M[i, col + 2] = v[0], v[1], v[2]


@stepping
def controller(i: int, X: npt.NDArray[np.float64], M: npt.NDArray[np.float64],
               S: npt.NDArray[np.float64], V: VehicleConst, G: FCGains, roll_bias: float,
               pitch_bias: float, dt: float) -> tuple[float, float, float, float]:
    """Rotor thrust fractions for vehicle i; updates its controller memory M[i]."""
    q = (X[i, L.QW], X[i, L.QX], X[i, L.QY], X[i, L.QZ])
    rate = (X[i, L.WX], X[i, L.WY], X[i, L.WZ])
    vel = (X[i, L.VX], X[i, L.VY], X[i, L.VZ])
    # Derivative terms use the measured change since the last step (PX4: vel_dot, rate_dot).
    vel_dot = ((vel[0] - M[i, L.PREV_VEL]) / dt, (vel[1] - M[i, L.PREV_VEL + 1]) / dt,
               (vel[2] - M[i, L.PREV_VEL + 2]) / dt)
    rate_dot = ((rate[0] - M[i, L.PREV_RATE]) / dt, (rate[1] - M[i, L.PREV_RATE + 1]) / dt,
                (rate[2] - M[i, L.PREV_RATE + 2]) / dt)
    _store3(M, i, L.PREV_VEL, vel)
    _store3(M, i, L.PREV_RATE, rate)

    if S[i, L.ARMED] < 0.5 or S[i, L.IDLE] > 0.5:
        # disarmed or landed at idle: the loops start afresh, holding the present yaw
        reset_memory(M, i, yaw_of(q[0], q[1], q[2], q[3]))
        idle = G.idle_thrust if S[i, L.ARMED] >= 0.5 else 0.0
        for k in range(4):
            M[i, L.MOTOR_CMD + k] = idle
        M[i, L.THRUST_SP] = idle
        return idle, idle, idle, idle

    vel_sp = position_stage((S[i, L.POS_SP], S[i, L.POS_SP + 1], S[i, L.POS_SP + 2]),
                            (S[i, L.VEL_SP], S[i, L.VEL_SP + 1], S[i, L.VEL_SP + 2]),
                            (X[i, L.PX], X[i, L.PY], X[i, L.PZ]), G)
    acc_sp, vel_int = velocity_stage(
        vel_sp, vel, vel_dot, (S[i, L.ACC_SP], S[i, L.ACC_SP + 1], S[i, L.ACC_SP + 2]),
        (M[i, L.VEL_INT], M[i, L.VEL_INT + 1], M[i, L.VEL_INT + 2]), G, dt)
    _store3(M, i, L.VEL_INT, vel_int)
    body_z, thrust = thrust_vector(acc_sp, V, G)
    M[i, L.THRUST_SP] = thrust / (4.0 * V.thrust_max)
    yaw_sp, yawrate_ff, M[i, L.YAW_HOLD] = yaw_setpoint(S[i, L.YAW_SP], S[i, L.YAWRATE_SP],
                                                       M[i, L.YAW_HOLD], dt)
    q_sp = attitude_setpoint(body_z, yaw_sp, roll_bias, pitch_bias)
    M[i, L.Q_SP], M[i, L.Q_SP + 1], M[i, L.Q_SP + 2], M[i, L.Q_SP + 3] = q_sp
    rate_sp = attitude_stage(q, q_sp, yawrate_ff, G)
    torque, rate_int = rate_stage(rate_sp, rate, rate_dot,
                                  (M[i, L.RATE_INT], M[i, L.RATE_INT + 1], M[i, L.RATE_INT + 2]),
                                  V, G, dt)
    _store3(M, i, L.RATE_INT, rate_int)
    u0, u1, u2, u3 = mix(V.mixer, torque[0], torque[1], torque[2], thrust)
    M[i, L.MOTOR_CMD], M[i, L.MOTOR_CMD + 1] = u0, u1
    M[i, L.MOTOR_CMD + 2], M[i, L.MOTOR_CMD + 3] = u2, u3
    return u0, u1, u2, u3
