"""Framing and value encoding: one fresh parser per datagram, PX4's bytewise parameter ints."""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import common as mav

MAV_PARAM_TYPE_INT32 = mav.MAV_PARAM_TYPE_INT32
MAV_PARAM_TYPE_REAL32 = mav.MAV_PARAM_TYPE_REAL32


@dataclass
class ParseStats:
    """What arrived that was not a usable MAVLink message (network input is hostile)."""

    datagrams: int = 0
    messages: int = 0
    bad_frames: int = 0
    errors: int = 0
    by_type: dict[str, int] = field(default_factory=dict)


def parse_datagram(data: bytes, stats: ParseStats) -> list[Any]:
    """Every valid MAVLink message in one UDP datagram; broken bytes are counted and dropped.

    A fresh parser per datagram: a truncated frame must not swallow the start of the next one.
    """
    stats.datagrams += 1
    parser = mav.MAVLink(None)
    parser.robust_parsing = True  # a CRC or length error yields MAVLink_bad_data, not an exception
    try:
        messages = parser.parse_buffer(data) or []
    except Exception:  # pymavlink raises many exception types on hostile bytes
        stats.errors += 1
        return []
    good = []
    for m in messages:
        name = m.get_type()
        if name == "BAD_DATA":
            stats.bad_frames += 1
            continue
        stats.messages += 1
        stats.by_type[name] = stats.by_type.get(name, 0) + 1
        good.append(m)
    return good


def encode_param(value: float, param_type: int) -> float:
    """The float that goes in PARAM_VALUE.param_value (INT32 bytewise, as PX4 and MAVSDK do)."""
    if param_type == MAV_PARAM_TYPE_INT32:
        return float(struct.unpack("<f", struct.pack("<i", int(value)))[0])
    return float(value)


def decode_param(raw: float, param_type: int) -> float:
    """The inverse of encode_param for a PARAM_SET."""
    if param_type == MAV_PARAM_TYPE_INT32:
        return float(struct.unpack("<i", struct.pack("<f", raw))[0])
    return float(raw)


def param_id(raw: str | bytes) -> str:
    """A PARAM_* id as text (16 bytes, NUL padded, possibly not terminated)."""
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", errors="replace")
    return raw.split("\x00", 1)[0]
