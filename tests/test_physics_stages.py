"""The rigid-body step's stages one by one, with numbers: motors, airspeed, forces, translation,
rotation, ground contact; and the step wiring them."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sitl import layout as L
from sitl.engine import Engine
from sitl.engine.physics import (
    body_airspeed,
    body_forces,
    ground_contact,
    motors,
    rigid_body_step,
    rotation,
    rotor_speed,
    translation,
)
from sitl.engine.quat import euler_to_quat, rot
from sitl.faults import ThrustLoss, Wind
from sitl.fcparams import FCProfile
from sitl.vehicle import GRAVITY, Vehicle, VehicleConst

DT = 0.002  # s
LEVEL = (1.0, 0.0, 0.0, 0.0)
IDENTITY = rot(*LEVEL)


@pytest.fixture(scope="module")
def hb(hummingbird: Vehicle) -> VehicleConst:
    return hummingbird.const()


def _hover_speed(v: Vehicle) -> float:
    return v.rotor_speed_max * math.sqrt(v.hover_thrust)


# ------------------------------------------------------------------ motors
def test_rotor_speed_esc_and_lag(hb: VehicleConst) -> None:
    """omega_c = omega_max sqrt(u), u clamped to [0, 1]; one step of lag covers a of the gap."""
    a_up, a_down = 0.3, 0.2
    assert rotor_speed(1.0, 0.0, hb.omega_max, a_up, a_down) == pytest.approx(0.3 * hb.omega_max)
    assert rotor_speed(1.7, 0.0, hb.omega_max, a_up, a_down) == rotor_speed(
        1.0, 0.0, hb.omega_max, a_up, a_down)
    assert rotor_speed(0.25, 100.0, hb.omega_max, a_up, a_down) == pytest.approx(
        100.0 + 0.3 * (0.5 * hb.omega_max - 100.0))
    # spinning down uses the down constant; a negative command is a stop
    assert rotor_speed(-0.5, 400.0, hb.omega_max, a_up, a_down) == pytest.approx(400.0 * 0.8)
    assert rotor_speed(0.25, 0.5 * hb.omega_max, hb.omega_max, a_up, a_down) == 0.5 * hb.omega_max


def test_motors_at_hover_balance_gravity(hummingbird: Vehicle, hb: VehicleConst) -> None:
    """Four healthy rotors at the hover speed: thrust m g and no torque."""
    w = _hover_speed(hummingbird)
    u = hummingbird.hover_thrust
    omega, thrust, torque, omega_sum = motors((u,) * 4, (w,) * 4, (1.0,) * 4, hb, 0.0, 0.0)
    assert omega == (w,) * 4  # no lag: the speeds are held
    assert thrust == pytest.approx(hummingbird.mass * GRAVITY, rel=1e-12)
    assert torque == pytest.approx((0.0, 0.0, 0.0), abs=1e-15)
    assert omega_sum == pytest.approx(4 * w, rel=1e-15)


# PX4 quad-X: rotor 1 front-right CCW, 2 rear-left CCW, 3 front-left CW, 4 rear-right CW.
# A weak rotor leaves the others' moments: the body tips towards it, and the yaw moment of the
# other spin direction is left unbalanced.
TORQUE_SIGNS = {1: (+1, -1, -1), 2: (-1, +1, -1), 3: (-1, -1, +1), 4: (+1, +1, +1)}


@pytest.mark.parametrize("rotor", [1, 2, 3, 4])
def test_motors_weak_rotor_torque(hummingbird: Vehicle, hb: VehicleConst, rotor: int) -> None:
    """Rotor r at 70%: roll and pitch torque 0.3 f times the lever, yaw 0.3 k_m w^2, signs by
    the layout; the thrust drops by 0.3 f."""
    w = _hover_speed(hummingbird)
    e = [0.7 if r == rotor - 1 else 1.0 for r in range(4)]
    eff = (e[0], e[1], e[2], e[3])
    _, thrust, (tx, ty, tz), _ = motors((0.0,) * 4, (w,) * 4, eff, hb, 0.0, 0.0)
    f = hb.k_f * w * w  # N, one healthy rotor
    lever = hummingbird.arm_length * math.sqrt(0.5)
    assert thrust == pytest.approx(3.7 * f, rel=1e-12)
    assert (np.sign(tx), np.sign(ty), np.sign(tz)) == TORQUE_SIGNS[rotor]
    assert abs(tx) == pytest.approx(0.3 * f * lever, rel=1e-9)
    assert abs(ty) == pytest.approx(0.3 * f * lever, rel=1e-9)
    assert abs(tz) == pytest.approx(0.3 * hb.k_m * w * w, rel=1e-9)


def test_motors_efficiency_is_clamped(hb: VehicleConst) -> None:
    """An efficiency above 1 is 1, below 0 is 0 (a thrust fault cannot add thrust)."""
    w = (500.0, 510.0, 520.0, 530.0)
    ok = motors((0.0,) * 4, w, (1.0, 1.0, 0.0, 1.0), hb, 0.0, 0.0)
    assert motors((0.0,) * 4, w, (1.5, 1.0, -0.3, 1.0), hb, 0.0, 0.0) == ok


# ------------------------------------------------------------------ air and forces
def test_body_airspeed() -> None:
    """R^T (v - wind): level it is v - wind; yawed 90 degrees (nose east) north is body left."""
    assert body_airspeed((1.0, 2.0, 3.0), (0.5, 0.0, -1.0), IDENTITY) == (0.5, 2.0, 4.0)
    air = body_airspeed((2.0, 0.0, 0.0), (0.0, 0.0, 0.0), rot(*euler_to_quat(0.0, 0.0, math.pi / 2)))
    assert air == pytest.approx((0.0, -2.0, 0.0), abs=1e-15)
    assert body_airspeed((1.0, -2.0, 0.5), (1.0, -2.0, 0.5), IDENTITY) == (0.0, 0.0, 0.0)


def test_body_forces(hb: VehicleConst) -> None:
    """Still air: the thrust alone along -z; forward airspeed: rotor plus parasitic drag."""
    assert body_forces((0.0, 0.0, 0.0), 2000.0, 4.9, hb) == (0.0, 0.0, -4.9)
    fx, fy, fz = body_forces((3.0, 0.0, 0.0), 2000.0, 4.9, hb)
    assert fx == pytest.approx(-hb.k_d * 2000.0 * 3.0 - hb.c_dx * 3.0 * 3.0, rel=1e-14)
    assert (fy, fz) == (0.0, -4.9)
    _, _, fz = body_forces((0.0, 0.0, -2.0), 2000.0, 4.9, hb)  # climbing: the air comes from above
    assert fz == pytest.approx(hb.k_z * 2000.0 * 2.0 + hb.c_dz * 2.0 * 2.0 - 4.9, rel=1e-14)


# ------------------------------------------------------------------ translation
def test_translation_hover_and_free_fall(hb: VehicleConst) -> None:
    """Thrust m g level: no acceleration; no force: g down, Verlet exact."""
    p, v, a = translation((1.0, 2.0, -3.0), (0.5, 0.0, 0.0), (0.0, 0.0, -hb.mass * GRAVITY),
                          IDENTITY, hb, DT)
    assert a == pytest.approx((0.0, 0.0, 0.0), abs=1e-15)
    assert p == pytest.approx((1.0 + 0.5 * DT, 2.0, -3.0), abs=1e-15)
    assert v == pytest.approx((0.5, 0.0, 0.0), abs=1e-15)
    p, v, a = translation((0.0, 0.0, -3.0), (0.0, 0.0, 1.0), (0.0, 0.0, 0.0), IDENTITY, hb, DT)
    assert a == (0.0, 0.0, GRAVITY)
    assert p[2] == pytest.approx(-3.0 + DT + 0.5 * GRAVITY * DT * DT, rel=1e-15)
    assert v[2] == pytest.approx(1.0 + GRAVITY * DT, rel=1e-15)


def test_translation_rotates_the_body_force(hb: VehicleConst) -> None:
    """Rolled right by 0.2 rad, the thrust pushes east by T sin 0.2 / m."""
    R = rot(*euler_to_quat(0.2, 0.0, 0.0))
    _, _, a = translation((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, -10.0), R, hb, DT)
    assert a == pytest.approx((0.0, 10.0 * math.sin(0.2) / hb.mass,
                               -10.0 * math.cos(0.2) / hb.mass + GRAVITY), abs=1e-12)


# ------------------------------------------------------------------ rotation
def test_rotation_torque_and_quaternion(hb: VehicleConst) -> None:
    """From rest, a roll torque tau: w = tau/J dt, turned by the mid-step rate over dt."""
    q, w = rotation(LEVEL, (0.0, 0.0, 0.0), (0.01, 0.0, 0.0), hb, DT)
    dw = 0.01 / hb.jxx
    assert w == pytest.approx((dw * DT, 0.0, 0.0), abs=1e-18)
    angle = 0.5 * dw * DT * DT
    assert q == pytest.approx((math.cos(angle / 2), math.sin(angle / 2), 0.0, 0.0), abs=1e-15)
    assert rotation(LEVEL, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), hb, DT) == (LEVEL, (0.0, 0.0, 0.0))


def test_rotation_gyroscopic_coupling(hb: VehicleConst) -> None:
    """Euler's equations without torque: w_y changes by -(J_xx - J_zz) w_z w_x / J_yy dt."""
    _, (wx, wy, wz) = rotation(LEVEL, (2.0, 0.0, 3.0), (0.0, 0.0, 0.0), hb, DT)
    assert (wx, wz) == (2.0, 3.0)
    assert wy == pytest.approx(-(hb.jxx - hb.jzz) * 3.0 * 2.0 / hb.jyy * DT, rel=1e-14)
    assert wy > 0.0  # the hummingbird's J_zz exceeds J_xx


def test_rotation_keeps_a_unit_quaternion(hb: VehicleConst) -> None:
    q = euler_to_quat(0.3, -0.2, 1.0)
    for _ in range(1000):
        q, _ = rotation(q, (3.0, -2.0, 1.5), (0.0, 0.0, 0.0), hb, DT)
    assert math.fsum(c * c for c in q) == pytest.approx(1.0, abs=1e-14)


# ------------------------------------------------------------------ ground contact
def test_ground_contact_in_the_air_changes_nothing() -> None:
    state = ((0.1, 0.2, 0.3), (0.01, 0.02, 0.03), euler_to_quat(0.1, 0.0, 0.5), (1.0, 2.0, 3.0))
    assert ground_contact(-0.5, *state) == (-0.5, *state, False)


def test_ground_contact_rests_level_at_its_yaw() -> None:
    """Touching with the rotors unable to lift (a_z >= 0): on the ground, still, level."""
    z, v, w, q, a, resting = ground_contact(0.01, (0.3, 0.2, 0.5), (0.1, 0.1, 0.1),
                                            euler_to_quat(0.1, -0.05, 0.8), (0.0, 0.0, 2.0))
    assert resting
    assert (z, v, w, a) == (0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    assert q == pytest.approx((math.cos(0.4), 0.0, 0.0, math.sin(0.4)), abs=1e-12)


def test_ground_contact_lifting_off_does_not_sink() -> None:
    """Touching while the thrust lifts (a_z < 0): put on the ground, moving up at most."""
    z, v, w, q, a, resting = ground_contact(0.01, (0.3, 0.2, 0.5), (0.1, 0.1, 0.1), LEVEL,
                                            (0.0, 0.0, -1.0))
    assert not resting
    assert (z, v, w, q, a) == (0.0, (0.3, 0.2, 0.0), (0.1, 0.1, 0.1), LEVEL, (0.0, 0.0, -1.0))
    assert ground_contact(0.0, (0.0, 0.0, -0.4), (0.0,) * 3, LEVEL, (0.0, 0.0, -1.0))[1][2] == -0.4


# ------------------------------------------------------------------ the whole step
def test_rigid_body_step_runs_the_stages(hummingbird: Vehicle, px4: FCProfile) -> None:
    """rigid_body_step is motors -> airspeed -> forces -> translation and rotation -> ground,
    exactly, with the faults read at time t (a weak rotor, a wind) and the arrays written."""
    e = Engine(hummingbird, px4)
    e.reset_hover([0.0, 0.0, -2.0], yaw=0.4)
    e.set_faults([ThrustLoss(rotor=2, efficiency=0.8), Wind(north_m_s=1.0, down_m_s=-0.5)])
    s, V = e.state, hummingbird.const()
    s.x[0, L.VX:L.VZ + 1] = (0.3, -0.1, 0.2)
    s.x[0, L.WX:L.WZ + 1] = (0.2, -0.1, 0.3)
    s.mem[0, L.CONTACT_T] = 0.7
    x = s.x[0].copy()
    u = (0.3, 0.35, 0.32, 0.31)
    omega, thrust, torque, omega_sum = motors(u, tuple(x[L.ROTOR:L.ROTOR + 4]),
                                              (1.0, 0.8, 1.0, 1.0), V, 0.4, 0.3)
    q = tuple(x[L.QW:L.QZ + 1])
    R = rot(*q)
    force = body_forces(body_airspeed(tuple(x[L.VX:L.VZ + 1]), (1.0, 0.0, -0.5), R), omega_sum,
                        thrust, V)
    p, v, a = translation(tuple(x[0:3]), tuple(x[L.VX:L.VZ + 1]), force, R, V, DT)
    q, w = rotation(q, tuple(x[L.WX:L.WZ + 1]), torque, V, DT)

    rigid_body_step(0, s.x, s.mem, s.faults, s.gusts, V, *u, 0.0, DT, 0.4, 0.3)
    assert tuple(s.x[0, L.ROTOR:L.ROTOR + 4]) == omega
    assert tuple(s.x[0, 0:3]) == p
    assert tuple(s.x[0, L.VX:L.VZ + 1]) == v
    assert tuple(s.x[0, L.QW:L.QZ + 1]) == q
    assert tuple(s.x[0, L.WX:L.WZ + 1]) == w
    assert tuple(s.mem[0, L.ACC:L.ACC + 3]) == a
    assert s.mem[0, L.CONTACT_T] == 0.0  # in the air: the land detector's clock is reset
