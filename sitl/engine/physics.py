"""6-DoF rigid-body quadrotor: first-order motors, rotor and parasitic drag, wind, ground contact.

The rotor-thrust faults act here, where each rotor's thrust and drag torque are formed, and
wind acts on the airspeed that the drag terms see.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from numba import njit

from sitl import layout as L
from sitl.engine.quat import qmul, rot, yaw_of
from sitl.vehicle import VehicleConst

LAND_REST = 1e-6  # m: within this of the ground the vehicle counts as touching it


@njit(cache=True, inline="always")
def fault_value(F: npt.NDArray[np.float64], i: int, ch: int, t: float) -> float:
    """The value of fault channel ch of vehicle i at time t (s): a step or a linear ramp."""
    onset = float(F[i, ch, L.ONSET])
    start = float(F[i, ch, L.START])
    if t < onset:
        return start
    target = float(F[i, ch, L.TARGET])
    ramp = float(F[i, ch, L.RAMP])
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


@njit(cache=True)
def rigid_body_step(i: int, X: npt.NDArray[np.float64], M: npt.NDArray[np.float64],
                    F: npt.NDArray[np.float64], W: npt.NDArray[np.float64], V: VehicleConst,
                    u0: float, u1: float, u2: float, u3: float, t: float, dt: float,
                    a_up: float, a_down: float) -> None:
    """Advance vehicle i by dt seconds under rotor thrust fractions u0..u3."""
    # --- motors: the ESC linearises thrust (omega_c = omega_max sqrt(u)), the rotor lags it
    thrust = 0.0
    tau_x = 0.0
    tau_y = 0.0
    tau_z = 0.0
    omega_sum = 0.0
    for r in range(4):
        u = u0 if r == 0 else (u1 if r == 1 else (u2 if r == 2 else u3))
        w_c = V.omega_max * math.sqrt(min(1.0, max(0.0, u)))
        w = X[i, L.ROTOR + r]
        w += (w_c - w) * (a_up if w_c > w else a_down)
        X[i, L.ROTOR + r] = w
        eff = min(1.0, max(0.0, fault_value(F, i, L.CH_THRUST + r, t)))
        f = eff * V.k_f * w * w
        thrust += f
        tau_x -= V.rotor_y[r] * f
        tau_y += V.rotor_x[r] * f
        tau_z += V.rotor_dir[r] * eff * V.k_m * w * w
        omega_sum += w

    qw, qx, qy, qz = X[i, L.QW], X[i, L.QX], X[i, L.QY], X[i, L.QZ]
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rot(qw, qx, qy, qz)
    # --- air-relative velocity in the body frame
    ux = X[i, L.VX] - wind_at(F, W, i, 0, t)
    uy = X[i, L.VY] - wind_at(F, W, i, 1, t)
    uz = X[i, L.VZ] - wind_at(F, W, i, 2, t)
    bx = r00 * ux + r10 * uy + r20 * uz
    by = r01 * ux + r11 * uy + r21 * uz
    bz = r02 * ux + r12 * uy + r22 * uz
    speed = math.sqrt(bx * bx + by * by + bz * bz)
    fbx = -V.k_d * omega_sum * bx - V.c_dx * speed * bx
    fby = -V.k_d * omega_sum * by - V.c_dy * speed * by
    fbz = -V.k_z * omega_sum * bz - V.c_dz * speed * bz - thrust
    # --- translation: velocity Verlet with the step's constant acceleration (exact in free fall)
    ax = (r00 * fbx + r01 * fby + r02 * fbz) / V.mass
    ay = (r10 * fbx + r11 * fby + r12 * fbz) / V.mass
    az = (r20 * fbx + r21 * fby + r22 * fbz) / V.mass + V.gravity
    px = X[i, L.PX] + X[i, L.VX] * dt + 0.5 * ax * dt * dt
    py = X[i, L.PY] + X[i, L.VY] * dt + 0.5 * ay * dt * dt
    pz = X[i, L.PZ] + X[i, L.VZ] * dt + 0.5 * az * dt * dt
    vx = X[i, L.VX] + ax * dt
    vy = X[i, L.VY] + ay * dt
    vz = X[i, L.VZ] + az * dt
    # --- rotation: Euler's equations, then the quaternion along the mid-step rate
    wx, wy, wz = X[i, L.WX], X[i, L.WY], X[i, L.WZ]
    dwx = (tau_x - (V.jzz - V.jyy) * wy * wz) / V.jxx
    dwy = (tau_y - (V.jxx - V.jzz) * wz * wx) / V.jyy
    dwz = (tau_z - (V.jyy - V.jxx) * wx * wy) / V.jzz
    mx, my, mz = wx + 0.5 * dwx * dt, wy + 0.5 * dwy * dt, wz + 0.5 * dwz * dt
    wx, wy, wz = wx + dwx * dt, wy + dwy * dt, wz + dwz * dt
    angle = math.sqrt(mx * mx + my * my + mz * mz) * dt
    if angle > 1e-12:
        s = math.sin(0.5 * angle) / (angle / dt)
        qw, qx, qy, qz = qmul(qw, qx, qy, qz, math.cos(0.5 * angle), mx * s, my * s, mz * s)
        n = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        qw, qx, qy, qz = qw / n, qx / n, qy / n, qz / n

    # --- ground contact at z = 0 (NED, home level): it never sinks, and while the rotors
    # cannot lift it, it rests level with friction holding it in place.
    if pz >= -LAND_REST:
        pz = 0.0
        vz = min(vz, 0.0)
        if az >= 0.0:
            vx = vy = vz = 0.0
            wx = wy = wz = 0.0
            yaw = yaw_of(qw, qx, qy, qz)
            qw, qx, qy, qz = math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw)
            ax = ay = az = 0.0
            M[i, L.CONTACT_T] += dt
        else:
            M[i, L.CONTACT_T] = 0.0
    else:
        M[i, L.CONTACT_T] = 0.0

    X[i, L.PX], X[i, L.PY], X[i, L.PZ] = px, py, pz
    X[i, L.VX], X[i, L.VY], X[i, L.VZ] = vx, vy, vz
    X[i, L.QW], X[i, L.QX], X[i, L.QY], X[i, L.QZ] = qw, qx, qy, qz
    X[i, L.WX], X[i, L.WY], X[i, L.WZ] = wx, wy, wz
    M[i, L.ACC], M[i, L.ACC + 1], M[i, L.ACC + 2] = ax, ay, az
