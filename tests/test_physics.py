"""Physics and flight-controller checks with numbers: hover, free fall, geometry, offsets, steps."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np
import pytest

from sitl import layout as L
from sitl.batch import Setpoints, fly, make_engine
from sitl.engine import Engine
from sitl.engine.physics import rigid_body_step
from sitl.faults import AttitudeBias, Fault, ThrustLoss, Wind
from sitl.fcparams import FCProfile
from sitl.vehicle import GRAVITY, Vehicle


def hold(engine: Engine, seconds: float) -> None:
    engine.advance(round(seconds * engine.physics_rate_hz))


def test_hover_thrust_equals_weight(vehicle: Vehicle, px4: FCProfile) -> None:
    """In steady hover the rotors' summed thrust equals m g to 0.1%, at rest."""
    e = Engine(vehicle, px4)
    e.reset_hover([0.0, 0.0, -2.0])
    hold(e, 5.0)
    thrust = vehicle.thrust_coefficient * float(np.sum(e.rotor_speeds**2))
    assert thrust == pytest.approx(vehicle.mass * GRAVITY, rel=1e-3)
    assert np.allclose(e.position, [[0.0, 0.0, -2.0]], atol=1e-4)
    assert np.abs(e.velocity).max() < 1e-4
    assert e.thrust_setpoint[0] == pytest.approx(vehicle.hover_thrust, rel=1e-3)


def test_free_fall_at_g(hummingbird: Vehicle, px4: FCProfile) -> None:
    """Disarmed in the air, a drag-free vehicle falls at exactly g; with drag, g at first."""
    nodrag = dataclasses.replace(hummingbird, rotor_drag_coefficient=0.0,
                                 induced_inflow_coefficient=0.0, parasitic_drag=(0.0, 0.0, 0.0))
    for v in (nodrag, hummingbird):
        e = Engine(v, px4)
        e.reset_hover([0.0, 0.0, -50.0])
        e.set_armed(False)
        e.state.x[:, L.ROTOR:L.ROTOR + 4] = 0.0  # rotors stopped (else they spin down first)
        e.advance(1)
        assert e.acceleration[0, 2] == pytest.approx(GRAVITY, rel=1e-3)
        hold(e, 1.0 - e.dt)
        fallen = e.position[0, 2] + 50.0
        if v is nodrag:
            assert fallen == pytest.approx(0.5 * GRAVITY, rel=1e-9)  # velocity Verlet is exact
            assert e.velocity[0, 2] == pytest.approx(GRAVITY, rel=1e-9)
        else:
            assert 0.45 * GRAVITY < fallen < 0.5 * GRAVITY  # drag slows the fall, a little


# PX4 quad-X, from the layout alone: losing thrust on a rotor tips the vehicle towards it
# (front-right down is +roll, -pitch) and leaves the other spin direction's drag torque unbalanced.
EXPECTED_SIGNS = {  # rotor: (roll, pitch, yaw) acceleration signs
    1: (+1, -1, -1),  # front-right, CCW
    2: (-1, +1, -1),  # rear-left, CCW
    3: (-1, -1, +1),  # front-left, CW
    4: (+1, +1, +1),  # rear-right, CW
}


@pytest.mark.parametrize("rotor", [1, 2, 3, 4])
def test_thrust_loss_rolls_pitches_yaws_as_the_geometry_says(vehicle: Vehicle, px4: FCProfile,
                                                              rotor: int) -> None:
    """Open loop, equal hover commands: a weak rotor i accelerates the body as the layout says."""
    e = Engine(vehicle, px4)
    e.reset_hover([0.0, 0.0, -5.0])
    e.set_faults([ThrustLoss(rotor=rotor, efficiency=0.7)])
    s, vc = e.state, vehicle.const()
    u = vehicle.hover_thrust
    a = 1.0 - math.exp(-e.dt / vc.tau_up)
    rigid_body_step(0, s.x, s.mem, s.faults, s.gusts, vc, u, u, u, u, 0.0, e.dt, a, a)
    rates = s.x[0, L.WX:L.WZ + 1]
    assert tuple(int(np.sign(r)) for r in rates) == EXPECTED_SIGNS[rotor]
    # and the roll/pitch magnitude is what the arm and inertia give: 0.3 of one rotor's thrust
    lever = vehicle.arm_length * math.sqrt(0.5)
    f = 0.3 * vehicle.mass * GRAVITY / 4.0
    assert abs(rates[0]) == pytest.approx(f * lever / vehicle.inertia[0] * e.dt, rel=0.02)


def _hover_with(faults: Sequence[Fault], fc: FCProfile, vehicle: Vehicle, seconds: float) -> Engine:
    e = Engine(vehicle, fc)
    e.reset_hover([0.0, 0.0, -3.0])
    e.set_faults(faults)
    hold(e, seconds)
    return e


def test_pd_keeps_an_offset_px4_integrators_remove_it(vehicle: Vehicle, pd: FCProfile,
                                                      px4: FCProfile) -> None:
    """30% thrust loss on rotor 1: PD settles off the setpoint; the PX4 cascade returns to it."""
    fault = [ThrustLoss(rotor=1, efficiency=0.7)]
    e_pd = _hover_with(fault, pd, vehicle, 20.0)
    offset_pd = float(np.linalg.norm(e_pd.position[0] - [0.0, 0.0, -3.0]))
    assert offset_pd > 0.10  # metres: a steady, clearly visible offset
    assert np.abs(e_pd.velocity).max() < 1e-3  # and it is steady, not a drift
    e_px4 = _hover_with(fault, px4, vehicle, 40.0)
    offset_px4 = float(np.linalg.norm(e_px4.position[0] - [0.0, 0.0, -3.0]))
    assert offset_px4 < 0.005
    assert offset_px4 < offset_pd / 20


def test_pd_roll_bias_offset_matches_the_gains(hummingbird: Vehicle, pd: FCProfile,
                                               px4: FCProfile) -> None:
    """A roll-command bias b needs a lateral demand g tan b; PD holds it with offset g tan b / kp."""
    b = -0.14
    e = _hover_with([AttitudeBias(roll_rad=b)], pd, hummingbird, 10.0)
    kp = pd.gains.pos_p_xy * pd.gains.vel_p_xy  # s^-2
    expected = GRAVITY * math.tan(b) / kp  # east offset, m (negative roll drifts west)
    assert e.position[0, 1] == pytest.approx(expected, rel=0.03)
    e = _hover_with([AttitudeBias(roll_rad=b)], px4, hummingbird, 40.0)
    assert abs(e.position[0, 1]) < 0.005


def test_wind_pushes_pd_downwind_px4_compensates(hummingbird: Vehicle, pd: FCProfile,
                                                 px4: FCProfile) -> None:
    """A 3 m/s north wind: the PD vehicle sits downwind (north), the PX4 one on its setpoint."""
    wind = [Wind(north_m_s=3.0)]
    assert _hover_with(wind, pd, hummingbird, 10.0).position[0, 0] > 0.02
    assert abs(_hover_with(wind, px4, hummingbird, 40.0).position[0, 0]) < 0.005


def test_gusts_are_seeded_and_move_the_vehicle(hummingbird: Vehicle, pd: FCProfile) -> None:
    """Gusts: the same seed repeats exactly, another seed differs, and they disturb the hover."""
    runs = [_hover_with([Wind(gust_m_s=1.5, seed=s)], pd, hummingbird, 8.0).position[0].copy()
            for s in (1, 1, 2)]
    assert np.array_equal(runs[0], runs[1])
    assert not np.allclose(runs[0], runs[2])
    assert np.linalg.norm(runs[0] - [0.0, 0.0, -3.0]) > 0.005


@pytest.mark.parametrize(("profile", "settle_s", "overshoot"), [("pd", 2.0, 0.05), ("px4", 8.0, 0.15)])
def test_step_response_settles(vehicle: Vehicle, profile: str, settle_s: float,
                               overshoot: float) -> None:
    """1 m steps in x and z settle to within 5 cm by settle_s, overshooting by at most `overshoot`."""
    for axis, target in ((0, [1.0, 0.0, -3.0]), (2, [0.0, 0.0, -4.0])):
        e = make_engine([[]], vehicle=vehicle, fc=profile, start=[0.0, 0.0, -3.0])
        h = fly(e, reference=lambda _t, tg=target: _const(tg),  # type: ignore[misc]
                duration_s=settle_s + 4.0, setpoint_rate_hz=50.0)
        along = h.position[:, 0, axis]
        sign = 1.0 if axis == 0 else -1.0
        err = sign * (along - target[axis])
        assert err.max() <= overshoot  # m, past the target
        late = h.t >= settle_s
        assert np.abs(err[late]).max() < 0.05


def _const(target: list[float]) -> Setpoints:
    return Setpoints(position=target, velocity=[0.0, 0.0, 0.0])


def test_yaw_setpoint_is_reached(hummingbird: Vehicle, px4: FCProfile) -> None:
    """A yaw setpoint of 1 rad is reached within 0.01 rad in 4 s."""
    e = Engine(hummingbird, px4)
    e.reset_hover([0.0, 0.0, -2.0])
    e.set_setpoint(position=[0.0, 0.0, -2.0], yaw=1.0)
    hold(e, 4.0)
    assert e.euler()[0, 2] == pytest.approx(1.0, abs=0.01)


def test_ground_contact_rest_takeoff_and_landing(vehicle: Vehicle, px4: FCProfile) -> None:
    """It rests on the ground without sinking, lifts off on a climb setpoint, lands and rests."""
    e = Engine(vehicle, px4)
    e.reset_on_ground([0.0, 0.0, 0.0])
    lowest = 0.0
    for _ in range(500):  # disarmed, then armed at idle: 1 s each, it must stay put
        e.advance(2)
        lowest = max(lowest, float(e.position[0, 2]))
    e.set_armed(True, idle=True)
    for _ in range(500):
        e.advance(2)
        lowest = max(lowest, float(e.position[0, 2]))
    assert lowest == 0.0
    assert e.contact_time[0] > 1.9
    e.set_armed(True)
    e.set_setpoint(position=[0.0, 0.0, -2.0], yaw=0.0)
    hold(e, 6.0)
    assert e.position[0, 2] == pytest.approx(-2.0, abs=0.05)
    assert e.contact_time[0] == 0.0
    e.set_setpoint(position=[np.nan, np.nan, np.nan], velocity=[0.0, 0.0, 0.7])  # descend
    for _ in range(2000):
        e.advance(2)
        lowest = max(lowest, float(e.position[0, 2]))
    assert lowest == 0.0  # never below the ground
    assert e.position[0, 2] == 0.0
    assert e.contact_time[0] > 1.0
    assert np.abs(e.velocity).max() == 0.0
