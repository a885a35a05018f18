"""A small pymavlink client for tests: one UDP socket, blocking receive with a deadline."""

from __future__ import annotations

import contextlib
import math
import os
import struct
import time
from collections.abc import Callable
from typing import Any

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mav

NAN = math.nan
GCS_SYSID, GCS_COMPID = 255, 190


class MavClient:
    """Writes to the SITL's `port`; with `listen`, from (and at) that local port.

    The offboard link sends only to its configured remote, 14540 + i (PX4 with -t), so a
    client on that link listens there, as MAVSDK's udpin://0.0.0.0:14540+i does; the GCS link
    latches its first sender, so any port will do there.
    """

    def __init__(self, port: int, sysid: int = GCS_SYSID, compid: int = GCS_COMPID,
                 listen: int | None = None) -> None:
        # MAVLink 2 from the first packet (as MAVSDK): pymavlink otherwise starts in MAVLink 1
        # and swaps its encoder, signing setup included, when the first v2 frame comes in
        os.environ["MAVLINK20"] = "1"
        self.conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=sysid,
                                               source_component=compid, dialect="common")
        if listen is not None:
            self.conn.port.bind(("127.0.0.1", listen))
        self.seen: list[Any] = []

    @property
    def mav(self) -> Any:
        return self.conn.mav

    @classmethod
    def offboard(cls, sitl: Any, sysid: int = GCS_SYSID, compid: int = GCS_COMPID) -> MavClient:
        """A client on the offboard link of `sitl` (a SitlProcess), where its companion sits."""
        return cls(sitl.offboard_port, sysid, compid, listen=14540 + sitl.instance)

    def close(self) -> None:
        self.conn.close()

    def heartbeat(self) -> None:
        self.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def recv(self, kind: str | tuple[str, ...], timeout: float = 5.0,
             cond: Callable[[Any], bool] = lambda _m: True,
             every: Callable[[], None] | None = None, every_s: float = 0.05) -> Any:
        """The next message of that type meeting cond; `every` runs each every_s meanwhile."""
        kinds = (kind,) if isinstance(kind, str) else kind
        end = time.monotonic() + timeout
        next_every = time.monotonic()
        while time.monotonic() < end:
            if every is not None and time.monotonic() >= next_every:
                every()
                next_every += every_s
            msg = self.conn.recv_match(blocking=True, timeout=0.01)
            if msg is None:
                continue
            self.seen.append(msg)
            if msg.get_type() in kinds and cond(msg):
                return msg
        raise TimeoutError(f"no {kinds} within {timeout} s")

    def command(self, target: int, command: int, *params: float, timeout: float = 5.0,
                every: Callable[[], None] | None = None) -> Any:
        p = [*params, *([0.0] * (7 - len(params)))]
        self.mav.command_long_send(target, 1, command, 0, *p)
        return self.recv("COMMAND_ACK", timeout, lambda m: m.command == command, every=every)

    def wait_for(self, cond: Callable[[], bool], timeout: float,
                 every: Callable[[], None] | None = None) -> None:
        """Keep receiving (and running `every`) until cond() holds."""
        end = time.monotonic() + timeout
        while not cond():
            if time.monotonic() > end:
                raise TimeoutError("condition not met")
            with contextlib.suppress(TimeoutError):
                self.recv(("LOCAL_POSITION_NED", "HEARTBEAT", "EXTENDED_SYS_STATE"), 0.2,
                          every=every)

    def saw(self, kind: str, cond: Callable[[Any], bool], timeout: float = 3.0,
            every: Callable[[], None] | None = None) -> Any:
        """A message of that kind meeting cond, already received or arriving within timeout."""
        for msg in self.seen:
            if msg.get_type() == kind and cond(msg):
                return msg
        return self.recv(kind, timeout, cond, every=every)

    def last(self, kind: str) -> Any:
        for msg in reversed(self.seen):
            if msg.get_type() == kind:
                return msg
        return None


def int_param(value: float) -> int:
    """Decode a PX4 bytewise INT32 parameter value."""
    return int(struct.unpack("<i", struct.pack("<f", value))[0])


def float_bits(value: int) -> float:
    return float(struct.unpack("<f", struct.pack("<i", value))[0])
