"""6-DoF rigid-body quadrotor: first-order motors, rotor and parasitic drag, wind, ground contact.

`rigid_body_step()` runs the stages of one physics step:

    motors            ESC and rotor lag -> rotor speeds, collective thrust, body torques
    body_airspeed     the air-relative velocity in the body frame (wind and gusts)
    body_forces       thrust, rotor drag and parasitic drag in the body frame
    translation       gravity added, position and velocity by velocity Verlet
    rotation          Euler's equations, the quaternion along the mid-step rate
    ground_contact    the ground at z = 0: no sinking, and rest while the rotors cannot lift

The rotor-thrust faults act in motors, where each rotor's thrust and drag torque are formed,
and wind acts on the airspeed that the drag terms see. Vectors pass between the stages as
tuples of their components, as in sitl/engine/fc.py.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from numba import njit

from sitl import layout as L
from sitl.engine.jit import stepping
from sitl.engine.quat import qmul, rot, yaw_of
from sitl.vehicle import VehicleConst

Vec3 = tuple[float, float, float]
Vec4 = tuple[float, float, float, float]
Rot = tuple[float, float, float, float, float, float, float, float, float]  # row major

LAND_REST = 1e-6  # m: within this of the ground the vehicle counts as touching it


@njit(cache=True, inline="always")
def fault_value(F: npt.NDArray[np.float64], i: int, ch: int, t: float) -> float:
    """The value of fault channel ch of vehicle i at time t (s): a step or a linear ramp."""
    # all four loaded before the first branch: loads inside the branches made this 40 ns a call
    # on x86-64 (measured 2026-12-18: the estimate's five calls a physics step were most of its
    # cost), up front it is 4 ns; the same arithmetic either way
    onset = float(F[i, ch, L.ONSET])
    start = float(F[i, ch, L.START])
    target = float(F[i, ch, L.TARGET])
    ramp = float(F[i, ch, L.RAMP])
    if t < onset:
        return start
    if ramp <= 0.0 or t >= onset + ramp:
        return target
    return start + (target - start) * (t - onset) / ramp


@njit(cache=True, inline="always")
def wind_at(F: npt.NDArray[np.float64], W: npt.NDArray[np.float64], i: int, axis: int,
            t: float) -> float:
    """Wind velocity along NED axis (m/s): the mean plus seeded sinusoidal gusts."""
    w = fault_value(F, i, L.CH_WIND + axis, t)
    amp = fault_value(F, i, L.CH_GUST, t)
    if amp != 0.0:
        for c in range(L.N_GUST_COMPONENTS):
            w += amp * W[i, axis, c, L.G_WEIGHT] * math.sin(
                W[i, axis, c, L.G_OMEGA] * t + W[i, axis, c, L.G_PHASE])
    return w


@njit(cache=True, inline="always")
def rotor_speed(u: float, omega: float, omega_max: float, a_up: float, a_down: float) -> float:
    """A rotor's speed (rad/s) one step on under the thrust fraction u.

    The ESC linearises thrust: it commands omega_c = omega_max sqrt(u) (u clamped to [0, 1]),
    so that u is a fraction of the maximum thrust (thrust goes with omega^2). The rotor follows
    omega_c with a first-order lag; a_up and a_down are the exact one-step responses
    1 - exp(-dt / tau) of the spin-up and spin-down time constants.
    """
    w_c = omega_max * math.sqrt(min(1.0, max(0.0, u)))
    return omega + (w_c - omega) * (a_up if w_c > omega else a_down)


@njit(cache=True, inline="always")
def motors(u: Vec4, omega: Vec4, efficiency: Vec4, V: VehicleConst, a_up: float,
           a_down: float) -> tuple[Vec4, float, Vec3, float]:
    """The four rotors one step on: their new speeds (rad/s), the collective thrust (N, along
    -body z), the body torque (N m, FRD) and the sum of the rotor speeds (rad/s, for the drag).

    Rotor r gives thrust e k_f w^2 at (rotor_x, rotor_y), so a roll torque -y f and a pitch
    torque x f, and a drag torque +-e k_m w^2 by its spin direction; e is the rotor-thrust
    fault's efficiency (1 healthy), clamped to [0, 1], which scales thrust and drag torque alike.
    """
    w = (rotor_speed(u[0], omega[0], V.omega_max, a_up, a_down),
         rotor_speed(u[1], omega[1], V.omega_max, a_up, a_down),
         rotor_speed(u[2], omega[2], V.omega_max, a_up, a_down),
         rotor_speed(u[3], omega[3], V.omega_max, a_up, a_down))
    thrust = 0.0
    tau_x = 0.0
    tau_y = 0.0
    tau_z = 0.0
    omega_sum = 0.0
    for r in range(4):
        eff = min(1.0, max(0.0, efficiency[r]))
        f = eff * V.k_f * w[r] * w[r]
        thrust += f
        tau_x -= V.rotor_y[r] * f
        tau_y += V.rotor_x[r] * f
        tau_z += V.rotor_dir[r] * eff * V.k_m * w[r] * w[r]
        omega_sum += w[r]
    return w, thrust, (tau_x, tau_y, tau_z), omega_sum


@njit(cache=True, inline="always")
def body_airspeed(vel: Vec3, wind: Vec3, R: Rot) -> Vec3:
    """The air-relative velocity (m/s) in the body frame: R^T (v - wind), v and wind in NED."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = R
    ux = vel[0] - wind[0]
    uy = vel[1] - wind[1]
    uz = vel[2] - wind[2]
    return (r00 * ux + r10 * uy + r20 * uz,
            r01 * ux + r11 * uy + r21 * uz,
            r02 * ux + r12 * uy + r22 * uz)


@njit(cache=True, inline="always")
def body_forces(air: Vec3, omega_sum: float, thrust: float, V: VehicleConst) -> Vec3:
    """The aerodynamic force (N, FRD body frame) at the body-frame airspeed `air` (m/s).

    Rotor drag grows with the rotor speeds times the airspeed (k_d horizontally, the induced
    inflow k_z vertically), parasitic drag with the airspeed squared (c_d per axis); the thrust acts along -z.
    """
    bx, by, bz = air
    speed = math.sqrt(bx * bx + by * by + bz * bz)
    return (-V.k_d * omega_sum * bx - V.c_dx * speed * bx,
            -V.k_d * omega_sum * by - V.c_dy * speed * by,
            -V.k_z * omega_sum * bz - V.c_dz * speed * bz - thrust)


@njit(cache=True, inline="always")
def translation(pos: Vec3, vel: Vec3, force: Vec3, R: Rot, V: VehicleConst,
                dt: float) -> tuple[Vec3, Vec3, Vec3]:
    """Position (m), velocity (m/s) and acceleration (m/s^2), NED, dt seconds on.

    The acceleration is R f / m + g for the body-frame force f (N), held over the step;
    velocity Verlet with a constant acceleration is exact for it (free fall falls g t^2 / 2).
    """
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = R
    fbx, fby, fbz = force
    ax = (r00 * fbx + r01 * fby + r02 * fbz) / V.mass
    ay = (r10 * fbx + r11 * fby + r12 * fbz) / V.mass
    az = (r20 * fbx + r21 * fby + r22 * fbz) / V.mass + V.gravity
    px = pos[0] + vel[0] * dt + 0.5 * ax * dt * dt
    py = pos[1] + vel[1] * dt + 0.5 * ay * dt * dt
    pz = pos[2] + vel[2] * dt + 0.5 * az * dt * dt
    return (px, py, pz), (vel[0] + ax * dt, vel[1] + ay * dt, vel[2] + az * dt), (ax, ay, az)


@njit(cache=True, inline="always")
def rotation(q: Vec4, rate: Vec3, torque: Vec3, V: VehicleConst,
             dt: float) -> tuple[Vec4, Vec3]:
    """Attitude quaternion (body -> NED, unit) and body rates (rad/s, FRD) dt seconds on.

    Euler's equations J dw/dt = tau - w x J w for the body torque tau (N m) and the diagonal
    inertia; the quaternion turns along the mid-step rate (the exponential map, second order
    in dt) and is renormalised against rounding.
    """
    qw, qx, qy, qz = q
    wx, wy, wz = rate
    tau_x, tau_y, tau_z = torque
    dwx = (tau_x - (V.jzz - V.jyy) * wy * wz) / V.jxx
    dwy = (tau_y - (V.jxx - V.jzz) * wz * wx) / V.jyy
    dwz = (tau_z - (V.jyy - V.jxx) * wx * wy) / V.jzz
    mx, my, mz = wx + 0.5 * dwx * dt, wy + 0.5 * dwy * dt, wz + 0.5 * dwz * dt
    wx, wy, wz = wx + dwx * dt, wy + dwy * dt, wz + dwz * dt
    angle = math.sqrt(mx * mx + my * my + mz * mz) * dt
    if angle > 1e-12:  # a negligible turn; at zero rate sin(angle/2) / rate would be 0 / 0
        s = math.sin(0.5 * angle) / (angle / dt)
        qw, qx, qy, qz = qmul(qw, qx, qy, qz, math.cos(0.5 * angle), mx * s, my * s, mz * s)
        n = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        qw, qx, qy, qz = qw / n, qx / n, qy / n, qz / n
    return (qw, qx, qy, qz), (wx, wy, wz)


@njit(cache=True, inline="always")
def ground_contact(pos_z: float, vel: Vec3, rate: Vec3, q: Vec4,
                   acc: Vec3) -> tuple[float, Vec3, Vec3, Vec4, Vec3, bool]:
    """The state after the ground at z = 0 (NED, home level), and whether the vehicle rests.

    It never sinks: at or below the ground it is put on it, moving up at most. While the
    rotors cannot lift it (the step's acceleration points down, a_z >= 0) it rests level at its
    yaw, friction holding it in place, and its acceleration reads zero.
    """
    vx, vy, vz = vel
    wx, wy, wz = rate
    qw, qx, qy, qz = q
    ax, ay, az = acc
    resting = False
    if pos_z >= -LAND_REST:
        pos_z = 0.0
        vz = min(vz, 0.0)
        if az >= 0.0:
            vx = vy = vz = 0.0
            wx = wy = wz = 0.0
            yaw = yaw_of(qw, qx, qy, qz)
            qw, qx, qy, qz = math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw)
            ax = ay = az = 0.0
            resting = True
    return pos_z, (vx, vy, vz), (wx, wy, wz), (qw, qx, qy, qz), (ax, ay, az), resting


@stepping
def rigid_body_step(i: int, X: npt.NDArray[np.float64], M: npt.NDArray[np.float64],
                    F: npt.NDArray[np.float64], W: npt.NDArray[np.float64], V: VehicleConst,
                    u0: float, u1: float, u2: float, u3: float, t: float, dt: float,
                    a_up: float, a_down: float) -> None:
    """Advance vehicle i by dt seconds under rotor thrust fractions u0..u3."""
    omega, thrust, torque, omega_sum = motors(
        (u0, u1, u2, u3), (X[i, L.ROTOR], X[i, L.ROTOR + 1], X[i, L.ROTOR + 2], X[i, L.ROTOR + 3]),
        (fault_value(F, i, L.CH_THRUST, t), fault_value(F, i, L.CH_THRUST + 1, t),
         fault_value(F, i, L.CH_THRUST + 2, t), fault_value(F, i, L.CH_THRUST + 3, t)),
        V, a_up, a_down)
    for r in range(4):
        X[i, L.ROTOR + r] = omega[r]
    q = (X[i, L.QW], X[i, L.QX], X[i, L.QY], X[i, L.QZ])
    R = rot(q[0], q[1], q[2], q[3])
    vel = (X[i, L.VX], X[i, L.VY], X[i, L.VZ])
    wind = (wind_at(F, W, i, 0, t), wind_at(F, W, i, 1, t), wind_at(F, W, i, 2, t))
    force = body_forces(body_airspeed(vel, wind, R), omega_sum, thrust, V)
    pos, vel, acc = translation((X[i, L.PX], X[i, L.PY], X[i, L.PZ]), vel, force, R, V, dt)
    q, rate = rotation(q, (X[i, L.WX], X[i, L.WY], X[i, L.WZ]), torque, V, dt)
    pz, vel, rate, q, acc, resting = ground_contact(pos[2], vel, rate, q, acc)
    # the land detector's clock: time at rest on the ground, reset by any lift
    M[i, L.CONTACT_T] = M[i, L.CONTACT_T] + dt if resting else 0.0

    X[i, L.PX], X[i, L.PY], X[i, L.PZ] = pos[0], pos[1], pz
    X[i, L.VX], X[i, L.VY], X[i, L.VZ] = vel
    X[i, L.QW], X[i, L.QX], X[i, L.QY], X[i, L.QZ] = q
    X[i, L.WX], X[i, L.WY], X[i, L.WZ] = rate
    M[i, L.ACC], M[i, L.ACC + 1], M[i, L.ACC + 2] = acc
