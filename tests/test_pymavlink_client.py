"""A second client, plain pymavlink on the GCS link: parameters, commands, offboard, failures."""

from __future__ import annotations

import itertools
import math

import pytest
from pymavlink.dialects.v20 import common as mav

from sitl.mavlink.modes import FlightMode
from tests.mavclient import GCS_COMPID, GCS_SYSID, NAN, MavClient, float_bits, int_param
from tests.support import sitl_process

pytestmark = pytest.mark.mavlink
POS_ONLY = 2552  # MAVSDK set_position_ned type_mask


def test_pymavlink_parameters_commands_offboard_and_motor_failure() -> None:
    with sitl_process(speed=2.0) as sitl:
        c = MavClient(sitl.gcs_port)
        sysid = sitl.system_id
        try:
            c.heartbeat()
            hb = c.recv("HEARTBEAT", 10.0, lambda m: m.get_srcSystem() == sysid)
            assert (hb.type, hb.autopilot) == (mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4)
            assert hb.custom_mode == FlightMode.AUTO_LOITER.custom_mode
            assert hb.base_mode & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED

            # the whole parameter list, with consistent count and indexes, PX4 types
            c.mav.param_request_list_send(sysid, 1)
            first = c.recv("PARAM_VALUE", 5.0)
            values = {first.param_id: first}
            while len(values) < first.param_count:
                m = c.recv("PARAM_VALUE", 5.0)
                values[m.param_id] = m
            assert sorted(m.param_index for m in values.values()) == list(range(first.param_count))
            assert values["MAV_SYS_ID"].param_type == mav.MAV_PARAM_TYPE_INT32
            assert int_param(values["MAV_SYS_ID"].param_value) == sysid
            assert values["COM_OF_LOSS_T"].param_type == mav.MAV_PARAM_TYPE_REAL32

            c.mav.param_set_send(sysid, 1, b"SYS_FAILURE_EN", float_bits(1), mav.MAV_PARAM_TYPE_INT32)
            echo = c.recv("PARAM_VALUE", 5.0, lambda m: m.param_id == "SYS_FAILURE_EN")
            assert int_param(echo.param_value) == 1
            c.mav.param_set_send(sysid, 1, b"MIS_TAKEOFF_ALT", 500.0, mav.MAV_PARAM_TYPE_REAL32)
            echo = c.recv("PARAM_VALUE", 5.0, lambda m: m.param_id == "MIS_TAKEOFF_ALT")
            assert echo.param_value == pytest.approx(2.5)  # out of range: refused, old value echoed

            # commands: acked to the requester; unknown ones UNSUPPORTED; info on request
            ack = c.command(sysid, 31000, 1.0)
            assert ack.result == mav.MAV_RESULT_UNSUPPORTED
            assert (ack.target_system, ack.target_component) == (GCS_SYSID, GCS_COMPID)
            ack = c.command(sysid, mav.MAV_CMD_REQUEST_MESSAGE, 148)
            assert ack.result == mav.MAV_RESULT_ACCEPTED
            assert c.recv("AUTOPILOT_VERSION", 3.0).capabilities & mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2
            ack = c.command(sysid, mav.MAV_CMD_DO_SET_MODE, 1, 6, 0)
            assert ack.result == mav.MAV_RESULT_TEMPORARILY_REJECTED  # no setpoint stream yet

            # rate control on this link: LOCAL_POSITION_NED at 4 Hz of simulated time
            ack = c.command(sysid, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 32, 250_000)
            assert ack.result == mav.MAV_RESULT_ACCEPTED
            stamps = [c.recv("LOCAL_POSITION_NED", 3.0).time_boot_ms for _ in range(7)]
            gaps = [b - a for a, b in itertools.pairwise(stamps[1:])]  # after the switch
            assert all(240 <= g <= 260 for g in gaps), gaps

            assert c.command(sysid, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
            assert c.command(sysid, mav.MAV_CMD_NAV_TAKEOFF, *([NAN] * 7)).result == 0
            c.wait_for(lambda: (m := c.last("LOCAL_POSITION_NED")) is not None and m.z < -2.3, 20.0)

            target = (2.0, 1.0, -2.5)

            def stream() -> None:
                c.mav.set_position_target_local_ned_send(0, sysid, 1, mav.MAV_FRAME_LOCAL_NED,
                                                         POS_ONLY, *target, 0, 0, 0, 0, 0, 0,
                                                         0.0, 0.0)

            stream()
            ack = c.command(sysid, mav.MAV_CMD_DO_SET_MODE, 129, 6, 0, every=stream)
            assert ack.result == mav.MAV_RESULT_ACCEPTED
            c.wait_for(lambda: (m := c.last("LOCAL_POSITION_NED")) is not None
                       and math.dist((m.x, m.y, m.z), target) < 0.1, 20.0, every=stream)

            # a motor off (MAV_CMD_INJECT_FAILURE behind SYS_FAILURE_EN), reported, then back
            ack = c.command(sysid, mav.MAV_CMD_INJECT_FAILURE, mav.FAILURE_UNIT_SYSTEM_MOTOR,
                            mav.FAILURE_TYPE_OFF, 2, every=stream)
            assert ack.result == mav.MAV_RESULT_ACCEPTED
            c.saw("STATUSTEXT", lambda m: "motor 2 off" in m.text, every=stream)
            ack = c.command(sysid, mav.MAV_CMD_INJECT_FAILURE, mav.FAILURE_UNIT_SYSTEM_MOTOR,
                            mav.FAILURE_TYPE_OK, 2, every=stream)
            assert ack.result == mav.MAV_RESULT_ACCEPTED

            assert c.command(sysid, mav.MAV_CMD_NAV_LAND, *([NAN] * 7)).result == 0
            c.wait_for(lambda: (m := c.last("HEARTBEAT")) is not None
                       and m.get_srcSystem() == sysid
                       and not m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED
                       and c.last("EXTENDED_SYS_STATE").landed_state == mav.MAV_LANDED_STATE_ON_GROUND,
                       40.0)
        finally:
            c.close()


def test_prearm_checks_refuse_arming_with_a_critical_battery() -> None:
    """Drain the simulated battery below BAT_CRIT_THR: arming is refused, with the reason."""
    with sitl_process(speed=4.0) as sitl:
        c = MavClient.offboard(sitl)
        sysid = sitl.system_id
        try:
            c.heartbeat()
            c.recv("HEARTBEAT", 10.0, lambda m: m.get_srcSystem() == sysid)
            for name, value in (("SIM_BAT_MIN_PCT", 2.0), ("SIM_BAT_DRAIN", 2.0)):
                c.mav.param_set_send(sysid, 1, name.encode(), value, mav.MAV_PARAM_TYPE_REAL32)
                echo = c.recv("PARAM_VALUE", 5.0, lambda m: m.param_id in ("SIM_BAT_MIN_PCT",
                                                                        "SIM_BAT_DRAIN"))
                assert (echo.param_id, echo.param_value) == (name, value)
            assert c.command(sysid, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
            c.wait_for(lambda: (m := c.last("SYS_STATUS")) is not None and m.battery_remaining < 5,
                       10.0)
            assert c.command(sysid, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0).result == 0
            status = c.recv("SYS_STATUS", 3.0)
            assert not status.onboard_control_sensors_health & mav.MAV_SYS_STATUS_PREARM_CHECK
            ack = c.command(sysid, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            assert ack.result == mav.MAV_RESULT_TEMPORARILY_REJECTED
            c.saw("STATUSTEXT", lambda m: "Arming denied: battery" in m.text)
            forced = c.command(sysid, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1, 21196)
            assert forced.result == mav.MAV_RESULT_ACCEPTED  # force arming skips the checks
        finally:
            c.close()
