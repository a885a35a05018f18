"""One MAVLink UDP link (asyncio datagram endpoint): parse what arrives, answer whoever writes."""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import common as mav

from sitl.mavlink.codec import ParseStats, parse_datagram
from sitl.mavlink.telemetry import StreamSchedule
from sitl.mavlink.tlog import TlogWriter

log = logging.getLogger(__name__)
Address = tuple[str, int]


class Link(asyncio.DatagramProtocol):
    """A PX4-style UDP link: sends to `remote` until someone writes, then to the last writer."""

    def __init__(self, name: str, system_id: int, remote: Address, streams: StreamSchedule,
                 on_message: Callable[[Link, Any], None], tlog: TlogWriter | None) -> None:
        self.name = name
        self.remote = remote
        self.streams = streams
        self.stats = ParseStats()
        self.sent = 0
        self.send_errors = 0
        self._encoder = mav.MAVLink(None, srcSystem=system_id, srcComponent=mav.MAV_COMP_ID_AUTOPILOT1)
        self._on_message = on_message
        self._tlog = tlog
        self._transport: asyncio.DatagramTransport | None = None

    # asyncio protocol ------------------------------------------------------------
    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self._transport = transport  # type: ignore[assignment]  # a datagram transport here

    def datagram_received(self, data: bytes, addr: Address) -> None:
        messages = parse_datagram(data, self.stats)
        if not messages:
            return
        self.remote = (addr[0], addr[1])  # answer whoever writes (PX4 follows its partner)
        for msg in messages:
            if self._tlog is not None:
                self._tlog.write(bytes(msg.get_msgbuf()))
            try:
                self._on_message(self, msg)
            except Exception:  # one bad message must not stop the flight controller
                self.stats.errors += 1
                log.exception("%s link: handling %s failed", self.name, msg.get_type())

    def error_received(self, exc: Exception) -> None:
        # ICMP port unreachable while nobody listens yet: normal for a SITL before its client
        self.send_errors += 1

    # sending ---------------------------------------------------------------------
    def send(self, msg: Any) -> None:
        if self._transport is None or self._transport.is_closing():
            return
        packet = msg.pack(self._encoder)
        self._encoder.seq = (self._encoder.seq + 1) % 256  # pack() does not advance it
        try:
            self._transport.sendto(packet, self.remote)
        except OSError:
            self.send_errors += 1
            return
        self.sent += 1
        if self._tlog is not None:
            self._tlog.write(packet)

    def close(self) -> None:
        if self._transport is not None:
            self._transport.close()
