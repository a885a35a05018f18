"""The flight controller's stages one by one, with numbers: position, velocity, thrust vector,
yaw, attitude setpoint, attitude, rates; and the driver wiring them in PX4's order."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
import pytest

from sitl import layout as L
from sitl.engine.core import quat_to_euler
from sitl.engine.fc import (
    attitude_setpoint,
    attitude_stage,
    controller,
    position_stage,
    rate_stage,
    thrust_vector,
    velocity_stage,
    yaw_setpoint,
)
from sitl.engine.mixer import mix
from sitl.engine.quat import euler_to_quat, rot
from sitl.fcparams import FCGains, FCProfile
from sitl.vehicle import GRAVITY, Vehicle, VehicleConst

Array = npt.NDArray[np.float64]
NAN = math.nan
DT = 0.002  # s, the shipped 500 Hz physics step


@pytest.fixture(scope="module")
def gains(px4: FCProfile) -> FCGains:
    """PX4's profile with distinct, round numbers where a test reads a gain back."""
    return px4.gains._replace(
        pos_p_xy=0.95, pos_p_z=1.0, vel_max_xy=12.0, vel_max_up=3.0, vel_max_down=1.5,
        vel_p_xy=2.0, vel_i_xy=0.5, vel_d_xy=0.2, vel_i_lim_xy=3.0,
        vel_p_z=4.0, vel_i_z=2.0, vel_d_z=0.1, vel_i_lim_z=4.0,
        att_p_roll=6.5, att_p_pitch=6.0, att_p_yaw=2.8,
        rate_max_roll=3.84, rate_max_pitch=3.5, rate_max_yaw=3.49,
        rate_p_roll=18.0, rate_p_pitch=17.0, rate_p_yaw=6.0,
        rate_i_roll=24.0, rate_i_pitch=20.0, rate_i_yaw=3.0,
        rate_d_roll=0.36, rate_d_pitch=0.3, rate_d_yaw=0.05,
        rate_i_lim_roll=60.0, rate_i_lim_pitch=50.0, rate_i_lim_yaw=10.0)


@pytest.fixture(scope="module")
def hb(hummingbird: Vehicle) -> VehicleConst:
    return hummingbird.const()


# ------------------------------------------------------------------ position: P + feed-forward
def test_position_stage_is_p_plus_feed_forward(gains: FCGains) -> None:
    """v_sp = K_p (p_sp - p) + v_ff per axis, horizontal and vertical gains apart."""
    v = position_stage((1.0, 2.0, -3.0), (0.1, -0.2, 0.3), (0.5, 1.0, -2.0), gains)
    assert v == pytest.approx((0.95 * 0.5 + 0.1, 0.95 * 1.0 - 0.2, 1.0 * -1.0 + 0.3), abs=1e-15)
    # a NaN feed-forward with a position setpoint counts as none
    v = position_stage((1.0, 2.0, -3.0), (NAN, NAN, NAN), (0.5, 1.0, -2.0), gains)
    assert v == pytest.approx((0.475, 0.95, -1.0), abs=1e-15)


def test_position_stage_limits_the_horizontal_norm(gains: FCGains) -> None:
    """A far target: the horizontal setpoint is cut to MPC_XY_VEL_MAX along its own direction."""
    vx, vy, vz = position_stage((30.0, 40.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), gains)
    assert (vx, vy) == pytest.approx((12.0 * 0.6, 12.0 * 0.8), rel=1e-12)  # not (12, 12)
    assert vz == 0.0


def test_position_stage_vertical_limits(gains: FCGains) -> None:
    """Down is limited to MPC_Z_VEL_MAX_DN, up to MPC_Z_VEL_MAX_UP (NED: up is negative)."""
    assert position_stage((0.0, 0.0, 10.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), gains)[2] == 1.5
    assert position_stage((0.0, 0.0, -10.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), gains)[2] == -3.0


def test_position_stage_nan_axis_stays_nan(gains: FCGains) -> None:
    """No position and no velocity on an axis: it stays NaN, the other is clamped on its own."""
    vx, vy, vz = position_stage((NAN, 100.0, NAN), (NAN, 0.0, NAN), (0.0, 0.0, 0.0), gains)
    assert math.isnan(vx)
    assert vy == 12.0  # 95 m/s demanded, the limit per axis
    assert math.isnan(vz)
    # velocity control only: the velocity setpoint passes, limited
    assert position_stage((NAN, NAN, NAN), (0.5, -2.0, 2.0), (9.0, 9.0, 9.0), gains) == (
        0.5, -2.0, 1.5)


# ------------------------------------------------------------------ velocity: PID
def test_velocity_stage_p_i_d_and_feed_forward(gains: FCGains) -> None:
    """a = K_p e + (I + K_i e dt) - K_d dv/dt + a_ff, per axis with its own gains."""
    (ax, ay, az), (ix, iy, iz) = velocity_stage(
        (1.0, -1.0, 0.5), (0.5, -0.5, 0.0), (0.3, -0.3, 1.0), (0.1, 0.0, -0.2),
        (0.2, -0.2, 1.0), gains, DT)
    assert ix == pytest.approx(0.2 + 0.5 * 0.5 * DT, rel=1e-14)
    assert iy == pytest.approx(-0.2 - 0.5 * 0.5 * DT, rel=1e-14)
    assert iz == pytest.approx(1.0 + 2.0 * 0.5 * DT, rel=1e-14)
    assert ax == pytest.approx(2.0 * 0.5 + ix - 0.2 * 0.3 + 0.1, rel=1e-14)
    assert ay == pytest.approx(2.0 * -0.5 + iy - 0.2 * -0.3, rel=1e-14)
    assert az == pytest.approx(4.0 * 0.5 + iz - 0.1 * 1.0 - 0.2, rel=1e-14)


def test_velocity_stage_integrator_limit(gains: FCGains) -> None:
    """The integrators stop at +-vel_i_lim (3 horizontal, 4 vertical m/s^2)."""
    _, (ix, iy, iz) = velocity_stage((50.0, -50.0, 50.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                                     (0.0, 0.0, 0.0), (2.99, -2.99, 3.99), gains, DT)
    assert (ix, iy, iz) == (3.0, -3.0, 4.0)


def test_velocity_stage_uncontrolled_axis(gains: FCGains) -> None:
    """A NaN velocity setpoint: the feed-forward alone (0 if NaN), and the integrator reset."""
    (ax, ay, az), (ix, iy, iz) = velocity_stage(
        (NAN, NAN, 1.0), (0.5, 0.5, 1.0), (1.0, 1.0, 0.0), (0.7, NAN, NAN), (1.0, 1.0, 1.0),
        gains, DT)
    assert (ax, ay, ix, iy) == (0.7, 0.0, 0.0, 0.0)
    assert az == 1.0  # e = 0 and no measured acceleration: the integrator alone
    assert iz == 1.0


# ------------------------------------------------------------------ thrust vector (ControlMath)
def test_thrust_vector_hover(gains: FCGains, hb: VehicleConst) -> None:
    """No acceleration demand: body z straight down the NED z axis, thrust m g."""
    body_z, thrust = thrust_vector((0.0, 0.0, 0.0), hb, gains)
    assert body_z == (0.0, 0.0, 1.0)
    assert thrust == pytest.approx(hb.mass * GRAVITY, rel=1e-15)


@pytest.mark.parametrize("acc", [(1.0, 0.0, 0.0), (0.0, -2.0, -1.0), (3.0, 4.0, 2.0)])
def test_thrust_vector_direction_and_vertical_demand(gains: FCGains, hb: VehicleConst,
                                                     acc: tuple[float, float, float]) -> None:
    """Direction (-a_x, -a_y, g) normalised; the thrust's vertical part delivers m (g - a_z)."""
    (bx, by, bz), thrust = thrust_vector(acc, hb, gains)
    n = math.sqrt(acc[0] ** 2 + acc[1] ** 2 + GRAVITY**2)
    assert (bx, by, bz) == pytest.approx((-acc[0] / n, -acc[1] / n, GRAVITY / n), rel=1e-14)
    assert thrust * bz == pytest.approx(hb.mass * (GRAVITY - acc[2]), rel=1e-14)
    # and the horizontal thrust is what the horizontal demand asks at that vertical demand
    assert -thrust * bx == pytest.approx(hb.mass * acc[0] * (GRAVITY - acc[2]) / GRAVITY,
                                         rel=1e-12, abs=1e-15)


def test_thrust_vector_tilt_limit(gains: FCGains, hb: VehicleConst) -> None:
    """30 m/s^2 north would tilt 72 degrees: body z stops at tilt_max, pointing the same way."""
    (bx, by, bz), thrust = thrust_vector((30.0, 0.0, 0.0), hb, gains)
    assert math.acos(bz) == pytest.approx(gains.tilt_max, rel=1e-12)
    assert bx == pytest.approx(-math.sin(gains.tilt_max), rel=1e-12)
    assert by == 0.0
    assert bx * bx + by * by + bz * bz == pytest.approx(1.0, rel=1e-14)
    assert thrust * bz == pytest.approx(hb.mass * GRAVITY, rel=1e-12)  # height still held


def test_thrust_vector_thrust_limits(gains: FCGains, hb: VehicleConst) -> None:
    """The magnitude stays within MPC_THR_MIN .. MPC_THR_MAX of the four rotors' maximum."""
    g = gains._replace(thrust_min=0.05, thrust_max=0.9)
    assert thrust_vector((0.0, 0.0, -100.0), hb, g)[1] == pytest.approx(0.9 * 4 * hb.thrust_max)
    assert thrust_vector((0.0, 0.0, 15.0), hb, g)[1] == pytest.approx(0.05 * 4 * hb.thrust_max)


# ------------------------------------------------------------------ yaw setpoint
def test_yaw_setpoint_absolute_rate_held() -> None:
    """Absolute yaw wins (no feed-forward); a rate moves the held yaw; neither holds it."""
    assert yaw_setpoint(1.0, 0.5, 0.3, 0.01) == (1.0, 0.0, 1.0)
    yaw, ff, hold = yaw_setpoint(NAN, 0.5, 0.3, 0.01)
    assert (yaw, ff, hold) == pytest.approx((0.305, 0.5, 0.305), rel=1e-14)
    assert yaw_setpoint(NAN, NAN, 0.3, 0.01) == (0.3, 0.0, 0.3)


def test_yaw_setpoint_wraps() -> None:
    """The held yaw stays in (-pi, pi]: pi - 0.001 + 1 rad/s * 0.01 s is -pi + 0.009."""
    yaw, _, hold = yaw_setpoint(NAN, 1.0, math.pi - 0.001, 0.01)
    assert yaw == hold == pytest.approx(-math.pi + 0.009, rel=1e-12)


# ------------------------------------------------------------------ attitude setpoint
def test_attitude_setpoint_level_is_identity_at_yaw_zero() -> None:
    assert attitude_setpoint((0.0, 0.0, 1.0), 0.0, 0.0, 0.0) == pytest.approx((1.0, 0.0, 0.0, 0.0),
                                                                             abs=1e-15)
    q = attitude_setpoint((0.0, 0.0, 1.0), 0.7, 0.0, 0.0)
    assert q == pytest.approx((math.cos(0.35), 0.0, 0.0, math.sin(0.35)), abs=1e-15)


@pytest.mark.parametrize("euler", [(0.2, -0.1, 0.0), (-0.3, 0.25, 1.2), (0.05, 0.4, -2.8)])
def test_attitude_setpoint_recovers_the_attitude_of_its_body_z(
        euler: tuple[float, float, float]) -> None:
    """bodyzToAttitude: the body z axis of an attitude and its yaw give that attitude back."""
    q = euler_to_quat(*euler)
    r = rot(*q)
    q_sp = attitude_setpoint((r[2], r[5], r[8]), euler[2], 0.0, 0.0)
    assert quat_to_euler(np.array(q_sp)) == pytest.approx(euler, abs=1e-12)


def test_attitude_setpoint_biases_add_to_the_commanded_angles() -> None:
    """A roll bias b on a level demand commands roll b; a pitch bias adds to the pitch alike."""
    b = -0.14
    q = attitude_setpoint((0.0, 0.0, 1.0), 0.0, b, 0.0)
    assert q == pytest.approx((math.cos(b / 2), math.sin(b / 2), 0.0, 0.0), abs=1e-15)
    r = rot(*euler_to_quat(0.1, 0.2, 0.5))
    q = attitude_setpoint((r[2], r[5], r[8]), 0.5, 0.03, -0.05)
    assert quat_to_euler(np.array(q)) == pytest.approx((0.13, 0.15, 0.5), abs=1e-12)


# ------------------------------------------------------------------ attitude: quaternion-error P
def test_attitude_stage_rate_is_twice_the_error_times_p(gains: FCGains) -> None:
    """r = 2 sign(q_e,w) q_e,xyz P: from level to roll e the roll rate is 2 sin(e/2) P."""
    e = 0.1
    q_sp = (math.cos(e / 2), math.sin(e / 2), 0.0, 0.0)
    r = attitude_stage((1.0, 0.0, 0.0, 0.0), q_sp, 0.0, gains)
    assert r == pytest.approx((2.0 * math.sin(e / 2) * 6.5, 0.0, 0.0), abs=1e-15)
    # the same setpoint written with the other sign is the same attitude: the short way round
    neg = (-q_sp[0], -q_sp[1], -q_sp[2], -q_sp[3])
    assert attitude_stage((1.0, 0.0, 0.0, 0.0), neg, 0.0, gains) == pytest.approx(r, abs=1e-15)
    # pitch and yaw with their gains, yaw-rate feed-forward added
    q_sp = euler_to_quat(0.0, 0.0, -0.2)
    r = attitude_stage((1.0, 0.0, 0.0, 0.0), q_sp, 0.4, gains)
    assert r == pytest.approx((0.0, 0.0, 2.0 * math.sin(-0.1) * 2.8 + 0.4), abs=1e-15)
    q_sp = euler_to_quat(0.0, 0.05, 0.0)
    r = attitude_stage(q_sp, q_sp, 0.0, gains)
    assert r == pytest.approx((0.0, 0.0, 0.0), abs=1e-15)  # on the setpoint: no rate


def test_attitude_stage_clamps_to_the_rate_limits(gains: FCGains) -> None:
    q_sp = euler_to_quat(1.5, -1.2, 0.0)
    r_roll, r_pitch, _ = attitude_stage((1.0, 0.0, 0.0, 0.0), q_sp, 0.0, gains)
    assert (r_roll, r_pitch) == (3.84, -3.5)
    assert attitude_stage((1.0, 0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), 10.0, gains)[2] == 3.49


# ------------------------------------------------------------------ rates: PID -> torque
def test_rate_stage_pid_times_inertia(gains: FCGains, hb: VehicleConst) -> None:
    """tau = J (K_p e + (I + K_i e dt) - K_d dw/dt), per axis with its own gains."""
    (tx, ty, tz), (i0, i1, i2) = rate_stage((1.0, -0.5, 0.2), (0.5, 0.0, 0.0), (2.0, -1.0, 4.0),
                                           (0.1, 0.2, -0.3), hb, gains, DT)
    assert (i0, i1, i2) == pytest.approx(
        (0.1 + 24.0 * 0.5 * DT, 0.2 + 20.0 * -0.5 * DT, -0.3 + 3.0 * 0.2 * DT), rel=1e-14)
    assert tx == pytest.approx(hb.jxx * (18.0 * 0.5 + i0 - 0.36 * 2.0), rel=1e-14)
    assert ty == pytest.approx(hb.jyy * (17.0 * -0.5 + i1 - 0.3 * -1.0), rel=1e-14)
    assert tz == pytest.approx(hb.jzz * (6.0 * 0.2 + i2 - 0.05 * 4.0), rel=1e-14)


def test_rate_stage_integrator_limits(gains: FCGains, hb: VehicleConst) -> None:
    _, ints = rate_stage((100.0, -100.0, 100.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                         (59.9, -49.9, 9.9), hb, gains, DT)
    assert ints == (60.0, -50.0, 10.0)


def test_rate_stage_on_the_setpoint_gives_no_torque(gains: FCGains, hb: VehicleConst) -> None:
    torque, ints = rate_stage((0.3, 0.1, -0.2), (0.3, 0.1, -0.2), (0.0, 0.0, 0.0),
                              (0.0, 0.0, 0.0), hb, gains, DT)
    assert torque == (0.0, 0.0, 0.0)
    assert ints == (0.0, 0.0, 0.0)


# ------------------------------------------------------------------ the driver
def _state() -> tuple[Array, Array, Array]:
    X = np.zeros((1, L.N_STATE))
    X[0, L.PX:L.PZ + 1] = (0.3, -0.2, -2.1)
    X[0, L.VX:L.VZ + 1] = (0.4, 0.1, -0.05)
    X[0, L.QW:L.QZ + 1] = euler_to_quat(0.05, -0.03, 0.2)
    X[0, L.WX:L.WZ + 1] = (0.1, -0.2, 0.05)
    M = np.zeros((1, L.N_MEM))
    M[0, L.PREV_VEL:L.PREV_VEL + 3] = (0.39, 0.11, -0.04)
    M[0, L.PREV_RATE:L.PREV_RATE + 3] = (0.09, -0.19, 0.06)
    M[0, L.VEL_INT:L.VEL_INT + 3] = (0.1, -0.1, 0.2)
    M[0, L.RATE_INT:L.RATE_INT + 3] = (0.5, -0.4, 0.1)
    M[0, L.YAW_HOLD] = 0.2
    S = np.full((1, L.N_SP), NAN)
    S[0, L.POS_SP:L.POS_SP + 3] = (1.0, 0.0, -2.0)
    S[0, L.VEL_SP:L.VEL_SP + 3] = (0.5, 0.0, 0.0)
    S[0, L.ACC_SP:L.ACC_SP + 3] = (0.2, 0.0, 0.0)
    S[0, L.YAWRATE_SP] = 0.3
    S[0, L.ARMED], S[0, L.IDLE] = 1.0, 0.0
    return X, M, S


def test_controller_runs_the_stages_in_order(gains: FCGains, hummingbird: Vehicle) -> None:
    """controller() is position -> velocity -> thrust vector -> yaw -> attitude setpoint ->
    attitude -> rates -> mixer, each stage's output the next one's input, exactly."""
    V = hummingbird.const()
    X, M, S = _state()
    x = X[0]
    q = tuple(x[L.QW:L.QZ + 1])
    vel, rate = tuple(x[L.VX:L.VZ + 1]), tuple(x[L.WX:L.WZ + 1])
    vel_dot = tuple((x[L.VX:L.VZ + 1] - M[0, L.PREV_VEL:L.PREV_VEL + 3]) / DT)
    rate_dot = tuple((x[L.WX:L.WZ + 1] - M[0, L.PREV_RATE:L.PREV_RATE + 3]) / DT)
    vel_sp = position_stage(tuple(S[0, 0:3]), tuple(S[0, 3:6]), tuple(x[0:3]), gains)
    acc_sp, vel_int = velocity_stage(vel_sp, vel, vel_dot, tuple(S[0, 6:9]),
                                     tuple(M[0, L.VEL_INT:L.VEL_INT + 3]), gains, DT)
    body_z, thrust = thrust_vector(acc_sp, V, gains)
    yaw, ff, hold = yaw_setpoint(S[0, L.YAW_SP], S[0, L.YAWRATE_SP], M[0, L.YAW_HOLD], DT)
    q_sp = attitude_setpoint(body_z, yaw, -0.1, 0.02)
    rate_sp = attitude_stage(q, q_sp, ff, gains)
    torque, rate_int = rate_stage(rate_sp, rate, rate_dot, tuple(M[0, L.RATE_INT:L.RATE_INT + 3]),
                                  V, gains, DT)
    expected = mix(V.mixer, *torque, thrust)

    u = controller(0, X, M, S, V, gains, -0.1, 0.02, DT)
    assert u == expected
    assert tuple(M[0, L.MOTOR_CMD:L.MOTOR_CMD + 4]) == expected
    assert tuple(M[0, L.VEL_INT:L.VEL_INT + 3]) == vel_int
    assert tuple(M[0, L.RATE_INT:L.RATE_INT + 3]) == rate_int
    assert tuple(M[0, L.Q_SP:L.Q_SP + 4]) == q_sp
    assert M[0, L.YAW_HOLD] == hold
    assert M[0, L.THRUST_SP] == thrust / (4.0 * V.thrust_max)
    assert tuple(M[0, L.PREV_VEL:L.PREV_VEL + 3]) == vel  # the next step's derivatives
    assert tuple(M[0, L.PREV_RATE:L.PREV_RATE + 3]) == rate
    assert min(expected) > 0.0  # a real flight case, not a saturated one
    assert max(expected) < 1.0


@pytest.mark.parametrize(("armed", "idle", "out"), [(0.0, 0.0, 0.0), (1.0, 1.0, 0.02)])
def test_controller_disarmed_or_idle_resets(gains: FCGains, hummingbird: Vehicle, armed: float,
                                            idle: float, out: float) -> None:
    """Disarmed: motors stopped; landed at idle: idle thrust. Either way the loops reset and
    hold the present yaw."""
    V = hummingbird.const()
    X, M, S = _state()
    S[0, L.ARMED], S[0, L.IDLE] = armed, idle
    assert controller(0, X, M, S, V, gains._replace(idle_thrust=0.02), 0.0, 0.0, DT) == (out,) * 4
    assert tuple(M[0, L.MOTOR_CMD:L.MOTOR_CMD + 4]) == (out,) * 4
    assert M[0, L.THRUST_SP] == out
    assert not M[0, L.VEL_INT:L.VEL_INT + 3].any()
    assert not M[0, L.RATE_INT:L.RATE_INT + 3].any()
    assert M[0, L.YAW_HOLD] == pytest.approx(0.2, abs=1e-12)
