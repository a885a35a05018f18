"""The fixed flight controller: PX4's multicopter cascade, for one vehicle of the batch.

position P -> velocity PID (feed-forward) -> thrust vector and attitude -> attitude P
-> rate PID -> mixer. A profile without integrators is the paper's PD controller. The
attitude-setpoint faults (roll and pitch bias) act here, where the commanded angles are formed.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from numba import njit

from sitl import layout as L
from sitl.engine.mixer import mix
from sitl.engine.quat import euler_to_quat, qmul, yaw_of
from sitl.fcparams import FCGains
from sitl.vehicle import VehicleConst

_EPS = 1e-9


@njit(cache=True, inline="always")
def _clamp(x: float, lim: float) -> float:
    return min(lim, max(-lim, x))


@njit(cache=True, inline="always")
def _velocity_sp(p_sp: float, v_ff: float, p: float, kp: float) -> float:
    if math.isfinite(p_sp):
        return kp * (p_sp - p) + (v_ff if math.isfinite(v_ff) else 0.0)
    return v_ff  # NaN stays NaN: no velocity control on this axis


@njit(cache=True, inline="always")
def _velocity_pid(M: npt.NDArray[np.float64], i: int, k: int, v_sp: float, v: float,
                  a_meas: float, a_ff: float, kp: float, ki: float, kd: float, lim: float,
                  dt: float) -> float:
    a_ff = a_ff if math.isfinite(a_ff) else 0.0
    if not math.isfinite(v_sp):
        M[i, L.VEL_INT + k] = 0.0
        return a_ff
    e = v_sp - v
    integral = _clamp(float(M[i, L.VEL_INT + k]) + ki * e * dt, lim)
    M[i, L.VEL_INT + k] = integral
    return kp * e + integral - kd * a_meas + a_ff


@njit(cache=True)
def reset_memory(M: npt.NDArray[np.float64], i: int, yaw: float) -> None:
    for k in range(3):
        M[i, L.VEL_INT + k] = 0.0
        M[i, L.RATE_INT + k] = 0.0
    M[i, L.YAW_HOLD] = yaw


@njit(cache=True)
def controller(i: int, X: npt.NDArray[np.float64], M: npt.NDArray[np.float64],
               S: npt.NDArray[np.float64], V: VehicleConst, G: FCGains, roll_bias: float,
               pitch_bias: float, dt: float) -> tuple[float, float, float, float]:
    """Rotor thrust fractions for vehicle i; updates its controller memory M[i]."""
    qw, qx, qy, qz = X[i, L.QW], X[i, L.QX], X[i, L.QY], X[i, L.QZ]
    wx, wy, wz = X[i, L.WX], X[i, L.WY], X[i, L.WZ]
    vx, vy, vz = X[i, L.VX], X[i, L.VY], X[i, L.VZ]
    # Derivative terms use the measured change since the last step (PX4: vel_dot, rate_dot).
    ax_m = (vx - M[i, L.PREV_VEL]) / dt
    ay_m = (vy - M[i, L.PREV_VEL + 1]) / dt
    az_m = (vz - M[i, L.PREV_VEL + 2]) / dt
    dwx = (wx - M[i, L.PREV_RATE]) / dt
    dwy = (wy - M[i, L.PREV_RATE + 1]) / dt
    dwz = (wz - M[i, L.PREV_RATE + 2]) / dt
    M[i, L.PREV_VEL], M[i, L.PREV_VEL + 1], M[i, L.PREV_VEL + 2] = vx, vy, vz
    M[i, L.PREV_RATE], M[i, L.PREV_RATE + 1], M[i, L.PREV_RATE + 2] = wx, wy, wz

    if S[i, L.ARMED] < 0.5 or S[i, L.IDLE] > 0.5:
        reset_memory(M, i, yaw_of(qw, qx, qy, qz))
        idle = G.idle_thrust if S[i, L.ARMED] >= 0.5 else 0.0
        for k in range(4):
            M[i, L.MOTOR_CMD + k] = idle
        M[i, L.THRUST_SP] = idle
        return idle, idle, idle, idle

    # --- position P with velocity feed-forward (per axis; NaN = that axis is not controlled)
    vsx = _velocity_sp(S[i, L.POS_SP], S[i, L.VEL_SP], X[i, L.PX], G.pos_p_xy)
    vsy = _velocity_sp(S[i, L.POS_SP + 1], S[i, L.VEL_SP + 1], X[i, L.PY], G.pos_p_xy)
    vsz = _velocity_sp(S[i, L.POS_SP + 2], S[i, L.VEL_SP + 2], X[i, L.PZ], G.pos_p_z)
    if math.isfinite(vsx) and math.isfinite(vsy):
        h = math.hypot(vsx, vsy)
        if h > G.vel_max_xy:
            vsx *= G.vel_max_xy / h
            vsy *= G.vel_max_xy / h
    else:  # a NaN axis stays uncontrolled; clamping it would invent a setpoint
        vsx = _clamp(vsx, G.vel_max_xy) if math.isfinite(vsx) else vsx
        vsy = _clamp(vsy, G.vel_max_xy) if math.isfinite(vsy) else vsy
    vsz = min(G.vel_max_down, max(-G.vel_max_up, vsz)) if math.isfinite(vsz) else vsz

    # --- velocity PID -> acceleration setpoint, m/s^2
    acc_x = _velocity_pid(M, i, 0, vsx, vx, ax_m, S[i, L.ACC_SP], G.vel_p_xy, G.vel_i_xy,
                          G.vel_d_xy, G.vel_i_lim_xy, dt)
    acc_y = _velocity_pid(M, i, 1, vsy, vy, ay_m, S[i, L.ACC_SP + 1], G.vel_p_xy, G.vel_i_xy,
                          G.vel_d_xy, G.vel_i_lim_xy, dt)
    acc_z = _velocity_pid(M, i, 2, vsz, vz, az_m, S[i, L.ACC_SP + 2], G.vel_p_z, G.vel_i_z,
                          G.vel_d_z, G.vel_i_lim_z, dt)

    # --- thrust vector (PX4 ControlMath): direction from the horizontal demand, tilt limited,
    # magnitude chosen so that the vertical component delivers the vertical demand.
    g = V.gravity
    bx, by, bz = -acc_x, -acc_y, g
    n = math.sqrt(bx * bx + by * by + bz * bz)
    bx, by, bz = bx / n, by / n, bz / n
    cos_max = math.cos(G.tilt_max)
    if bz < cos_max:
        h = math.hypot(bx, by)
        s = math.sin(G.tilt_max) / max(h, _EPS)
        bx, by, bz = bx * s, by * s, cos_max
    thrust_up = V.mass * (g - acc_z) / bz  # N along -body_z
    t_min = G.thrust_min * 4.0 * V.thrust_max
    t_max = G.thrust_max * 4.0 * V.thrust_max
    thrust = min(t_max, max(t_min, thrust_up))
    M[i, L.THRUST_SP] = thrust / (4.0 * V.thrust_max)

    # --- yaw setpoint: absolute, from a rate, or held
    yaw_sp = S[i, L.YAW_SP]
    yawrate_ff = 0.0
    if math.isfinite(yaw_sp):
        M[i, L.YAW_HOLD] = yaw_sp
    else:
        yr = S[i, L.YAWRATE_SP]
        if math.isfinite(yr):
            yawrate_ff = yr
            y = M[i, L.YAW_HOLD] + yr * dt
            M[i, L.YAW_HOLD] = math.atan2(math.sin(y), math.cos(y))  # wrap to (-pi, pi]
        yaw_sp = M[i, L.YAW_HOLD]

    # --- attitude setpoint (PX4 bodyzToAttitude), then the commanded-angle faults
    cyaw, syaw = math.cos(yaw_sp), math.sin(yaw_sp)
    # x_b = y_C x z_b with y_C = (-sin yaw, cos yaw, 0)
    xbx = cyaw * bz
    xby = syaw * bz
    xbz = -syaw * by - cyaw * bx
    nx = math.sqrt(xbx * xbx + xby * xby + xbz * xbz)
    xbx, xby, xbz = xbx / nx, xby / nx, xbz / nx
    # y_b = z_b x x_b; only the entries needed for the Euler angles are formed
    ybz = bx * xby - by * xbx
    roll_sp = math.atan2(ybz, bz) + roll_bias
    pitch_sp = math.asin(min(1.0, max(-1.0, -xbz))) + pitch_bias
    sw, sx, sy, sz = euler_to_quat(roll_sp, pitch_sp, math.atan2(xby, xbx))
    M[i, L.Q_SP], M[i, L.Q_SP + 1], M[i, L.Q_SP + 2], M[i, L.Q_SP + 3] = sw, sx, sy, sz

    # --- attitude P on the quaternion error -> body-rate setpoint
    ew, ex, ey, ez = qmul(qw, -qx, -qy, -qz, sw, sx, sy, sz)
    sign = 1.0 if ew >= 0.0 else -1.0
    r_roll = _clamp(2.0 * sign * ex * G.att_p_roll, G.rate_max_roll)
    r_pitch = _clamp(2.0 * sign * ey * G.att_p_pitch, G.rate_max_pitch)
    r_yaw = _clamp(2.0 * sign * ez * G.att_p_yaw + yawrate_ff, G.rate_max_yaw)

    # --- rate PID -> angular acceleration -> torque, N m
    e0, e1, e2 = r_roll - wx, r_pitch - wy, r_yaw - wz
    M[i, L.RATE_INT] = _clamp(M[i, L.RATE_INT] + G.rate_i_roll * e0 * dt, G.rate_i_lim_roll)
    M[i, L.RATE_INT + 1] = _clamp(M[i, L.RATE_INT + 1] + G.rate_i_pitch * e1 * dt,
                                  G.rate_i_lim_pitch)
    M[i, L.RATE_INT + 2] = _clamp(M[i, L.RATE_INT + 2] + G.rate_i_yaw * e2 * dt, G.rate_i_lim_yaw)
    alpha_x = G.rate_p_roll * e0 + M[i, L.RATE_INT] - G.rate_d_roll * dwx
    alpha_y = G.rate_p_pitch * e1 + M[i, L.RATE_INT + 1] - G.rate_d_pitch * dwy
    alpha_z = G.rate_p_yaw * e2 + M[i, L.RATE_INT + 2] - G.rate_d_yaw * dwz
    u0, u1, u2, u3 = mix(V.mixer, V.jxx * alpha_x, V.jyy * alpha_y, V.jzz * alpha_z, thrust)
    M[i, L.MOTOR_CMD], M[i, L.MOTOR_CMD + 1] = u0, u1
    M[i, L.MOTOR_CMD + 2], M[i, L.MOTOR_CMD + 3] = u2, u3
    return u0, u1, u2, u3
