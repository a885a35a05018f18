"""The commander without a network: modes, failsafes, auto-disarm and geofence, in sim time."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mav

from sitl.faults import ThrustLoss
from sitl.mavlink import battery
from sitl.mavlink.battery import Battery
from sitl.mavlink.commander import ACCEPTED, DENIED, REJECTED
from sitl.mavlink.modes import FlightMode
from sitl.mavlink.navigator import Setpoint
from sitl.mavlink.params import load_param_table
from sitl.mavlink.server import ServerOptions, SitlServer
from sitl.mavlink.telemetry import STREAMABLE
from sitl.vehicle import load_vehicle


class Sim:
    """A SitlServer without sockets, stepped by hand; STATUSTEXTs land in `texts`."""

    def __init__(self, **options: object) -> None:
        self.server = SitlServer(ServerOptions(**options))  # type: ignore[arg-type]
        self.texts: list[str] = []
        self.c = self.server.commander
        self.c.emit = lambda _sev, text: self.texts.append(text)
        self.e = self.server.engine

    def run(self, seconds: float, offboard: Setpoint | None = None) -> None:
        n_sub = self.server.config.commander_substeps
        for _ in range(round(seconds * self.server.config.commander_rate_hz)):
            if offboard is not None:
                self.c.offboard_setpoint(offboard)
            self.server.step(n_sub)

    @property
    def z(self) -> float:
        return float(self.e.position[0, 2])


def _airborne(sim: Sim, altitude: float = 3.0) -> None:
    sim.server.params.set("MIS_TAKEOFF_ALT", altitude)
    assert sim.c.arm() == ACCEPTED
    assert sim.c.takeoff(math.nan) == ACCEPTED
    sim.run(8.0)
    assert sim.c.mode == FlightMode.AUTO_LOITER  # takeoff ends in Hold by itself
    assert sim.z == pytest.approx(-altitude, abs=0.1)


def test_takeoff_then_hold_then_land_and_auto_disarm() -> None:
    sim = Sim()
    assert sim.c.landed
    assert sim.c.landed_state == 1
    _airborne(sim)
    assert "Takeoff detected" in sim.texts
    assert sim.c.disarm() == DENIED  # not in the air
    assert sim.c.set_mode(FlightMode.AUTO_LAND) == ACCEPTED
    sim.run(1.0)
    assert sim.c.landed_state == 4  # LANDING
    sim.run(10.0)
    assert not sim.c.armed  # COM_DISARM_LAND after touchdown
    assert "Disarmed by landing" in sim.texts
    assert sim.z == 0.0


def test_preflight_auto_disarm_and_mode_refusals() -> None:
    sim = Sim()
    assert sim.c.set_mode(FlightMode.POSCTL) == REJECTED  # no RC in SITL
    assert sim.c.set_mode(FlightMode.OFFBOARD) == REJECTED  # no setpoint stream
    assert sim.c.takeoff(math.nan) == REJECTED  # disarmed
    assert sim.c.arm() == ACCEPTED
    sim.run(11.0)
    assert not sim.c.armed
    assert "Disarmed by auto preflight disarming" in sim.texts
    assert sim.z == 0.0  # armed on the ground at idle: it never left


@pytest.mark.parametrize(("action", "mode"), [(0, FlightMode.AUTO_RTL), (3, FlightMode.AUTO_RTL),
                                              (4, FlightMode.AUTO_LAND), (5, FlightMode.AUTO_LOITER)])
def test_offboard_loss_runs_com_obl_rc_act_after_com_of_loss_t(action: int, mode: FlightMode) -> None:
    sim = Sim()
    sim.server.params.set("COM_OBL_RC_ACT", action)
    _airborne(sim)
    hold = Setpoint((1.0, 0.0, -3.0), (0.0, 0.0, 0.0))
    sim.run(0.2, offboard=hold)
    assert sim.c.set_mode(FlightMode.OFFBOARD) == ACCEPTED
    sim.run(3.0, offboard=hold)
    assert sim.c.mode == FlightMode.OFFBOARD
    sim.run(0.95)  # setpoints stop: nothing yet within COM_OF_LOSS_T = 1 s
    assert sim.c.mode == FlightMode.OFFBOARD
    sim.run(0.1)
    assert sim.c.mode == mode
    assert sim.c.failsafe
    assert sim.c.system_status == 5  # MAV_STATE_CRITICAL


def test_a_pause_of_the_process_counts_against_the_offboard_timeout() -> None:
    """Simulated time stops with the process; stalled() ages the setpoint by the pause: a pause
    shorter than COM_OF_LOSS_T changes nothing, a longer one is an offboard loss at once."""
    sim = Sim()
    sim.server.params.set("COM_OBL_RC_ACT", 5)
    _airborne(sim)
    hold = Setpoint((1.0, 0.0, -3.0), (0.0, 0.0, 0.0))
    sim.run(0.2, offboard=hold)
    assert sim.c.set_mode(FlightMode.OFFBOARD) == ACCEPTED
    sim.run(1.0, offboard=hold)
    modes = []
    sim.c.stalled(0.6)
    modes.append(sim.c.mode)
    sim.run(0.1, offboard=hold)  # a fresh setpoint after the short pause: on it goes
    sim.c.stalled(0.6)
    sim.c.stalled(0.6)  # two pauses without a setpoint between them add up
    modes.append(sim.c.mode)
    assert modes == [FlightMode.OFFBOARD, FlightMode.AUTO_LOITER]
    assert sim.c.failsafe
    assert not sim.c.offboard_fresh(sim.e.t)


def test_return_climbs_flies_home_and_lands() -> None:
    sim = Sim()
    sim.server.params.set("RTL_RETURN_ALT", 6.0)
    _airborne(sim)
    far = Setpoint((8.0, 6.0, -3.0), (0.0, 0.0, 0.0))
    sim.run(0.2, offboard=far)
    sim.c.set_mode(FlightMode.OFFBOARD)
    sim.run(12.0, offboard=far)
    assert np.allclose(sim.e.position[0], [8.0, 6.0, -3.0], atol=0.1)
    assert sim.c.set_mode(FlightMode.AUTO_RTL) == ACCEPTED
    peak = 0.0
    for _ in range(60):
        sim.run(0.5)
        peak = min(peak, sim.z)
    assert peak == pytest.approx(-6.0, abs=0.3)  # climbed to RTL_RETURN_ALT first
    assert np.hypot(*sim.e.position[0, :2]) < 0.3
    assert sim.z == 0.0
    assert not sim.c.armed


def test_geofence_refuses_far_setpoints_and_holds_on_a_breach() -> None:
    sim = Sim()
    sim.server.params.set("GF_MAX_HOR_DIST", 10.0)
    _airborne(sim)
    assert not sim.c.offboard_setpoint(Setpoint((50.0, 0.0, -3.0)))
    assert "Geofence: setpoint outside the fence refused" in sim.texts
    # a velocity setpoint carries it out of the fence: GF_ACTION 2 = Hold
    out = Setpoint(velocity=(4.0, 0.0, 0.0), position=(math.nan, math.nan, -3.0))
    sim.run(0.2, offboard=out)
    sim.c.set_mode(FlightMode.OFFBOARD)
    sim.run(6.0, offboard=out)
    assert sim.c.mode == FlightMode.AUTO_LOITER
    assert "Geofence violated" in sim.texts
    # Hold brakes from 4 m/s as PX4 does (MPC_ACC_HOR 3 m/s^2, MPC_JERK_AUTO 4 m/s^3: about
    # 4 m), from a breach detected just past 10 m
    assert np.hypot(*sim.e.position[0, :2]) < 16.0


def test_every_streamable_message_has_a_builder() -> None:
    sim = Sim()
    assert set(sim.server.telemetry.builders) == STREAMABLE
    for build in sim.server.telemetry.builders.values():
        assert build().get_type() in STREAMABLE


def test_sim_parameters_show_the_configured_faults_and_drive_them() -> None:
    sim = Sim(faults=[ThrustLoss.paper(2, 0.7)])
    assert sim.server.params["SIM_THR_EFF3"] == 0.7  # the paper's propeller 2 is PX4 motor 3
    assert sim.server.params.set("SIM_FLT_RAMP", 2.0) is None
    assert sim.server.params.set("SIM_THR_EFF3", 0.5) is None
    sim.run(1.0)
    assert sim.e.channel(2) == pytest.approx(0.6, abs=0.01)  # halfway along the 2 s ramp
    assert sim.server.params.set("SIM_THR_EFF3", 1.5) is not None  # out of range: refused
    assert sim.server.params["SIM_THR_EFF3"] == 0.5


@pytest.mark.parametrize(("param7", "expected", "text"), [
    (3.0, 2.5, "Using minimum takeoff altitude: 2.50 m"),  # MAVProxy's `takeoff 3`: AMSL, raised
    (math.nan, 2.5, "Using minimum takeoff altitude: 2.50 m"),  # MAVSDK: the minimum
    (488.0 + 6.0, 6.0, None),  # 6 m above home, AMSL: as asked
])
def test_takeoff_altitude_is_amsl_and_never_below_mis_takeoff_alt(
        param7: float, expected: float, text: str | None) -> None:
    """PX4's navigator: home + MIS_TAKEOFF_ALT at least; a lower or NaN param7 takes that."""
    sim = Sim()
    sim.server.params.set("MIS_TAKEOFF_ALT", 2.5)
    home_amsl = sim.server.config.home.altitude_m
    assert home_amsl == 488.0  # params/sim.yaml, which the cases above assume
    assert sim.c.arm() == ACCEPTED
    assert sim.c.takeoff(param7) == ACCEPTED
    sim.run(10.0)
    assert sim.c.mode == FlightMode.AUTO_LOITER
    assert -sim.z == pytest.approx(expected, abs=0.15)
    if text is not None:
        assert text in sim.texts
    assert not any("denied" in t for t in sim.texts)


def test_takeoff_above_the_fence_ceiling_is_denied_with_the_reason() -> None:
    sim = Sim()
    assert sim.c.arm() == ACCEPTED
    assert sim.c.takeoff(488.0 + 500.0) == DENIED
    assert "Takeoff denied: altitude 500.0 m above the geofence ceiling 120 m" in sim.texts


def test_land_is_accepted_on_ground_contact_in_offboard_and_disarmed() -> None:
    """A path below the ground: the vehicle touches down in Offboard, Land is accepted there,
    it disarms and ends in Hold, armable again; Land on a disarmed vehicle is accepted (PX4
    >= 1.14 allows any mode change disarmed) and then arming is refused until Hold."""
    sim = Sim()
    _airborne(sim, 1.0)
    under = Setpoint((0.0, 0.0, 3.0), (0.0, 0.0, 0.0))  # 3 m below home
    sim.run(0.2, offboard=under)
    assert sim.c.set_mode(FlightMode.OFFBOARD) == ACCEPTED
    sim.run(1.5, offboard=under)
    assert sim.c.landed
    assert sim.c.armed
    assert sim.c.mode == FlightMode.OFFBOARD
    assert sim.c.set_mode(FlightMode.AUTO_LAND) == ACCEPTED
    sim.run(3.0)
    assert not sim.c.armed
    assert sim.c.mode == FlightMode.AUTO_LOITER
    assert sim.c.prearm_failure() is None
    assert sim.c.set_mode(FlightMode.AUTO_LAND) == ACCEPTED  # disarmed: accepted
    assert sim.c.arm() == REJECTED
    assert "Arming denied: mode AUTO_LAND is not armable" in sim.texts
    assert sim.c.set_mode(FlightMode.AUTO_LOITER) == ACCEPTED
    assert sim.c.arm() == ACCEPTED


def test_sys_status_reports_the_fence_healthy_until_a_breach() -> None:
    """GEOFENCE present, enabled and healthy from the first SYS_STATUS (MAVProxy said "fence
    breach" at connect without the health bit); cleared by a breach."""
    bit = 0x100000  # MAV_SYS_STATUS_GEOFENCE
    sim = Sim()
    first = sim.server.telemetry.sys_status()
    assert first.onboard_control_sensors_present & bit
    assert first.onboard_control_sensors_enabled & bit
    assert first.onboard_control_sensors_health & bit
    sim.server.params.set("GF_MAX_HOR_DIST", 10.0)
    _airborne(sim)
    out = Setpoint(velocity=(4.0, 0.0, 0.0), position=(math.nan, math.nan, -3.0))
    sim.run(0.2, offboard=out)
    sim.c.set_mode(FlightMode.OFFBOARD)
    sim.run(6.0, offboard=out)
    assert "Geofence violated" in sim.texts
    assert not sim.server.telemetry.sys_status().onboard_control_sensors_health & bit


def test_battery_drains_while_armed_down_to_its_floor_and_counts_the_charge_drawn() -> None:
    params = load_param_table()
    params.set("SIM_BAT_DRAIN", 10.0)
    params.set("SIM_BAT_MIN_PCT", 40.0)
    b = Battery(params, load_vehicle("hummingbird"), t=0.0)
    b.drain(1.0, armed=False)
    assert b.remaining == 1.0
    b.drain(1.0, armed=True)
    assert b.remaining == pytest.approx(0.9)
    b.drain(100.0, armed=True)
    assert b.remaining == 0.4
    assert b.level == battery.OK
    params.set("BAT_LOW_THR", 0.5)
    assert b.level == battery.LOW
    params.set("BAT_CRIT_THR", 0.5)
    assert b.level == battery.CRITICAL
    assert b.charge_state == mav.MAV_BATTERY_CHARGE_STATE_CRITICAL
    volts, amps = b.electrics(3.6, armed=True, mean_motor_command=b.vehicle.hover_thrust)
    assert volts == pytest.approx(b.vehicle.battery_cells * 3.78)
    assert amps > 0
    assert b.consumed_mah == pytest.approx(amps)
    assert b.electrics(7.2, armed=False, mean_motor_command=0.5)[1] == 0.0
    assert b.consumed_mah == pytest.approx(amps)


@pytest.mark.parametrize("mode", [FlightMode.AUTO_LOITER, FlightMode.AUTO_LAND])
@pytest.mark.parametrize("at_rest", [False, True])
def test_hold_and_land_take_over_from_the_last_offboard_setpoints_motion(
        mode: FlightMode, at_rest: bool) -> None:
    """As PX4's FlightTaskAuto, Hold and Land start from the last setpoint, its velocity and the
    acceleration the controller made of it, and brake from there at MPC_JERK_AUTO: after
    velocity setpoints that flip +-1 m/s every step (best's correction fed forward on PX4), the
    mode entered on an upward one climbs on for metres (PX4 SIH: 2.8 m); after 0.3 s of
    setpoints at rest it stays where it was entered."""
    sim = Sim()
    _airborne(sim)
    up = Setpoint((0.0, 0.0, -3.0), (0.0, 0.0, -1.0))
    down = Setpoint((0.0, 0.0, -3.0), (0.0, 0.0, 1.0))
    sim.run(0.2, offboard=up)
    assert sim.c.set_mode(FlightMode.OFFBOARD) == ACCEPTED
    for k in range(40):
        sim.run(0.05, offboard=up if k % 2 else down)  # k = 39, the last: up
    if at_rest:
        sim.run(0.3, offboard=Setpoint((0.0, 0.0, sim.z), (0.0, 0.0, 0.0)))
    entered_z = sim.z
    assert sim.c.set_mode(mode) == ACCEPTED
    heights = []
    for _ in range(30):
        sim.run(0.1)
        heights.append(entered_z - sim.z)
    if at_rest:
        assert max(heights) < 0.05, heights
    else:
        assert max(heights) > 2.0, heights  # measured 4.1 m here (PX4 SIH, one flight: 2.8)
    assert sim.c.mode == mode
