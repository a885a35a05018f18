"""SET_POSITION_TARGET_LOCAL_NED decoding: every type_mask MAVSDK sends, frames, bad values."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mav

from sitl.mavlink.handlers import setpoint_from_local_ned
from sitl.mavlink.navigator import Setpoint

NAN = math.nan
HERE = np.array([1.0, 2.0, -3.0])


def msg(mask: int, frame: int = mav.MAV_FRAME_LOCAL_NED, pos=(4.0, 5.0, -6.0),
        vel=(0.5, -0.5, 0.1), acc=(0.2, 0.3, -0.4), yaw=0.7, yaw_rate=0.1):
    return mav.MAVLink_set_position_target_local_ned_message(0, 1, 1, frame, mask, *pos, *vel,
                                                             *acc, yaw, yaw_rate)


def same(a: tuple[float, ...], b: tuple[float, ...]) -> bool:
    return all((math.isnan(x) and math.isnan(y)) or x == pytest.approx(y) for x, y in zip(a, b, strict=True))


@pytest.mark.parametrize(("mask", "pos", "vel", "acc", "yaw", "yaw_rate"), [
    (2552, (4.0, 5.0, -6.0), (NAN,) * 3, (NAN,) * 3, 0.7, NAN),  # set_position_ned
    (2503, (NAN,) * 3, (0.5, -0.5, 0.1), (NAN,) * 3, 0.7, NAN),  # set_velocity_ned
    (2496, (4.0, 5.0, -6.0), (0.5, -0.5, 0.1), (NAN,) * 3, 0.7, NAN),  # set_position_velocity_ned
    (2048, (4.0, 5.0, -6.0), (0.5, -0.5, 0.1), (0.2, 0.3, -0.4), 0.7, NAN),  # ...acceleration_ned
    (3135, (NAN,) * 3, (NAN,) * 3, (0.2, 0.3, -0.4), NAN, NAN),  # set_acceleration_ned
])
def test_every_mavsdk_type_mask_in_local_ned(mask: int, pos: tuple[float, ...], vel: tuple[float, ...],
                                             acc: tuple[float, ...], yaw: float, yaw_rate: float) -> None:
    sp = setpoint_from_local_ned(msg(mask), HERE, 0.0)
    assert isinstance(sp, Setpoint)
    assert same(sp.position, pos)
    assert same(sp.velocity, vel)
    assert same(sp.acceleration, acc)
    assert same((sp.yaw, sp.yaw_rate), (yaw, yaw_rate))


def test_body_velocity_turns_with_the_heading() -> None:
    """set_velocity_body (1479, BODY_NED): forward 1 m/s at heading 90 deg is east."""
    sp = setpoint_from_local_ned(msg(1479, mav.MAV_FRAME_BODY_NED, vel=(1.0, 0.0, 0.0)), HERE,
                                 math.pi / 2)
    assert isinstance(sp, Setpoint)
    assert sp.velocity == pytest.approx((0.0, 1.0, 0.0))
    assert sp.yaw_rate == pytest.approx(0.1)
    assert math.isnan(sp.yaw)


def test_offset_frame_is_relative_to_the_vehicle() -> None:
    sp = setpoint_from_local_ned(msg(2552, mav.MAV_FRAME_LOCAL_OFFSET_NED, pos=(1.0, 0.0, 0.0)),
                                 HERE, 0.0)
    assert isinstance(sp, Setpoint)
    assert sp.position == pytest.approx((2.0, 2.0, -3.0))


@pytest.mark.parametrize(("message", "reason"), [
    (msg(2552, pos=(NAN, 0.0, -2.0)), "non-finite"),
    (msg(2503, vel=(math.inf, 0.0, 0.0)), "non-finite"),
    (msg(2552, yaw=NAN), "non-finite yaw"),
    (msg(0x0DFF), "empty"),
    (msg(2552, frame=mav.MAV_FRAME_GLOBAL), "frame"),
    (msg(2048 | (1 << 9)), "force"),
])
def test_bad_setpoints_are_ignored_with_a_reason(message: object, reason: str) -> None:
    result = setpoint_from_local_ned(message, HERE, 0.0)
    assert isinstance(result, str)
    assert reason in result


def test_ignored_fields_may_hold_garbage() -> None:
    """A NaN in a field the mask ignores is fine (MAVSDK leaves unused fields at 0 or NaN)."""
    sp = setpoint_from_local_ned(msg(2552, vel=(NAN, NAN, NAN), acc=(math.inf,) * 3), HERE, 0.0)
    assert isinstance(sp, Setpoint)


def test_acceleration_feed_forward_is_clipped() -> None:
    sp = setpoint_from_local_ned(msg(2048, acc=(1e6, -1e6, 5.0)), HERE, 0.0)
    assert isinstance(sp, Setpoint)
    assert sp.acceleration == (20.0, -20.0, 5.0)
