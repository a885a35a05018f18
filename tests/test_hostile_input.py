"""Network input is hostile: 10,000+ bad packets while flying; the SITL answers and stays safe."""

from __future__ import annotations

import math
import random
import socket

import pytest
from pymavlink.dialects.v20 import common as mav

from sitl.mavlink.codec import ParseStats, parse_datagram
from tests.mavclient import NAN, MavClient
from tests.support import sitl_process

pytestmark = pytest.mark.mavlink
POS_ONLY = 2552
POS_VEL = 2496
HOLD_AT = (1.0, -1.0, -2.5)


def _frame(encoder: mav.MAVLink, msg: object) -> bytes:
    return bytes(msg.pack(encoder))  # type: ignore[attr-defined]


def hostile_packets(rng: random.Random, sysid: int, n: int) -> list[bytes]:
    """Random bytes, truncated and CRC-broken frames, other systems, NaN/inf/far setpoints,
    unknown commands and nonsense parameters, shuffled."""
    enc = mav.MAVLink(None, srcSystem=200, srcComponent=190)
    valid = [
        mav.MAVLink_command_long_message(sysid, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 21196,
                                         0, 0, 0, 0, 0),
        mav.MAVLink_set_position_target_local_ned_message(0, sysid, 1, 1, POS_ONLY, 40.0, 0, -2,
                                                          0, 0, 0, 0, 0, 0, 0, 0),
        mav.MAVLink_param_set_message(sysid, 1, b"SIM_THR_EFF1", 0.0, 9),
    ]
    makers = [
        lambda: rng.randbytes(rng.randint(1, 280)),
        lambda: _frame(enc, rng.choice(valid))[: rng.randint(1, 20)],  # truncated
        lambda: _broken(_frame(enc, rng.choice(valid)), rng),  # CRC or payload corrupted
        lambda: _frame(enc, mav.MAVLink_command_long_message(  # another system: force disarm
            rng.choice([0x63, 0x7F, 200]), 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 21196,
            0, 0, 0, 0, 0)),
        lambda: _frame(enc, mav.MAVLink_set_position_target_local_ned_message(
            0, sysid, 1, 1, POS_VEL, rng.choice([NAN, math.inf, -math.inf, 1.0]), NAN, -2.5,
            rng.choice([NAN, math.inf]), 0, 0, 0, 0, 0, 0, 0)),
        lambda: _frame(enc, mav.MAVLink_set_position_target_local_ned_message(  # kilometres away
            0, sysid, 1, 1, POS_ONLY, rng.uniform(-5e3, 5e3), rng.choice([3e3, -3e3, 1e30]),
            rng.uniform(-3e3, -200.0), 0, 0, 0, 0, 0, 0, 0, 0)),
        lambda: _frame(enc, mav.MAVLink_set_position_target_local_ned_message(  # odd frames/masks
            0, sysid, 1, rng.choice([0, 3, 11, 21, 99]), rng.randint(0, 0xFFFF), 0, 0, 0,
            0, 0, 0, 0, 0, 0, 0, 0)),
        lambda: _frame(enc, mav.MAVLink_command_long_message(  # unknown commands
            sysid, 1, rng.randint(30000, 40000), 0, *(rng.choice([NAN, 1e38, -1.0]) for _ in range(7)))),
        lambda: _frame(enc, mav.MAVLink_param_set_message(
            sysid, 1, rng.randbytes(16), rng.choice([NAN, math.inf, 1e9]), rng.randint(0, 12))),
        lambda: _frame(enc, mav.MAVLink_param_set_message(sysid, 1, b"SIM_THR_EFF1", NAN, 9)),
    ]
    return [rng.choice(makers)() for _ in range(n)]


def _broken(frame: bytes, rng: random.Random) -> bytes:
    b = bytearray(frame)
    i = rng.randrange(1, len(b))
    b[i] ^= 1 << rng.randrange(8)
    return bytes(b)


def test_the_parser_survives_every_kind_of_garbage() -> None:
    """Offline first: no exception escapes, and nothing invalid comes out as a message."""
    rng = random.Random(1)
    stats = ParseStats()
    for packet in hostile_packets(rng, 1, 5000) + [rng.randbytes(65_000)]:
        for msg in parse_datagram(packet, stats):
            assert msg.get_type() != "BAD_DATA"
    assert stats.datagrams == 5001
    assert stats.bad_frames + stats.errors > 0


def test_ten_thousand_hostile_packets_while_holding_offboard() -> None:
    rng = random.Random(7)
    with sitl_process() as sitl:
        c = MavClient.offboard(sitl)
        sysid = sitl.system_id
        attacker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            c.heartbeat()
            c.recv("HEARTBEAT", 10.0, lambda m: m.get_srcSystem() == sysid)

            def hold() -> None:
                c.mav.set_position_target_local_ned_send(0, sysid, 1, 1, POS_ONLY, *HOLD_AT,
                                                         0, 0, 0, 0, 0, 0, 0.0, 0.0)

            assert c.command(sysid, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1, every=hold).result == 0
            hold()
            assert c.command(sysid, mav.MAV_CMD_DO_SET_MODE, 129, 6, 0, every=hold).result == 0
            c.wait_for(lambda: (m := c.last("LOCAL_POSITION_NED")) is not None
                       and math.dist((m.x, m.y, m.z), HOLD_AT) < 0.05, 20.0, every=hold)
            packets = hostile_packets(rng, sysid, 10_500)
            worst = 0.0
            for k in range(0, len(packets), 50):
                for p in packets[k:k + 50]:
                    attacker.sendto(p, ("127.0.0.1", sitl.offboard_port))
                c.recv("LOCAL_POSITION_NED", 2.0, every=hold)  # the link still streams...
                m = c.last("LOCAL_POSITION_NED")
                values = (m.x, m.y, m.z, m.vx, m.vy, m.vz)
                assert all(math.isfinite(v) for v in values)
                worst = max(worst, math.dist((m.x, m.y, m.z), HOLD_AT))
            assert worst < 0.1, f"the vehicle strayed {worst:.3f} m from its setpoint"
            # ...it still answers, flies offboard, armed, with healthy rotors
            hb = c.recv("HEARTBEAT", 3.0, lambda h: h.get_srcSystem() == sysid, every=hold)
            assert hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED
            assert hb.custom_mode == 6 << 16
            c.mav.param_request_read_send(sysid, 1, b"SIM_THR_EFF1", -1)
            assert c.recv("PARAM_VALUE", 3.0, every=hold).param_value == 1.0
            ack = c.command(sysid, 31234, every=hold)
            assert ack.result == mav.MAV_RESULT_UNSUPPORTED
        finally:
            attacker.close()
            c.close()
    log = "\n".join(sitl.output)
    assert "Geofence: setpoint outside the fence refused" in log  # the far setpoints were seen
    assert "param refused" in log  # and the NaN parameter writes
