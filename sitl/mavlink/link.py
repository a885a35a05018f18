"""One MAVLink UDP link (asyncio datagram endpoint) as PX4's mavlink module runs one.

Partner: PX4 sends everything a link has to say to one address. Started with `-t HOST -o PORT`
the partner is fixed from the start ("remote" here); without `-t` PX4 sends to
127.0.0.1:PORT until the first datagram arrives and then latches that sender for good
(mavlink_receiver.cpp, `set_client_source_initialized`; "first" here). Either way it never
changes again. Messages from other senders are still handled, as PX4 handles them (it does not
filter by source address), but nothing is sent to them: their acks and answers go to the partner.
Two deliberate differences: only a datagram holding a valid (and, with signing on, accepted)
MAVLink message latches the partner, where PX4 latches on any bytes; and there is no broadcast
(PX4's MAV_BROADCAST is off by default and loopback has no broadcast address).
"""

from __future__ import annotations

import asyncio
import logging
import socket
import time
from collections.abc import Callable, Iterator
from typing import Any, Literal

from pymavlink.dialects.v20 import common as mav

from sitl.mavlink.codec import ParseStats, parse_datagram
from sitl.mavlink.linkdelay import DelayedQueue, LinkDelay
from sitl.mavlink.signing import SignatureCheck, SigningKey
from sitl.mavlink.telemetry import StreamSchedule
from sitl.mavlink.tlog import TlogWriter

log = logging.getLogger(__name__)
Address = tuple[str, int]
Partner = Literal["remote", "first"]
PARTNERS: tuple[Partner, ...] = ("remote", "first")
SETPOINT_MESSAGES = frozenset({"SET_POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_GLOBAL_INT",
                               "SET_ATTITUDE_TARGET"})
MAX_DRAIN = 10_000  # datagrams read at once after a stall (a default receive buffer holds ~2,000)
# wall seconds a drain may take: a flood refills the socket as fast as it is read, so "until
# empty" has no end; what is left after this is served by the loop as it arrives (it is no older
# than the loop's own pace), and the simulation, its telemetry and timers run again meanwhile
DRAIN_BUDGET_S = 0.2
_UDP_MAX = 65_535
StallCheck = Callable[["Link", bytes, Address], bool]


def open_socket(bind: str, port: int) -> socket.socket:
    """A non-blocking UDP socket bound to bind:port (OSError if taken)."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.bind((bind, port))
    except OSError:
        sock.close()
        raise
    sock.setblocking(False)
    return sock


class Link(asyncio.DatagramProtocol):
    """A PX4-style UDP link: one latched partner, optional signing, optional emulated latency."""

    def __init__(self, name: str, system_id: int, link_id: int, remote: Address,
                 partner: Partner, streams: StreamSchedule,
                 on_message: Callable[[Link, Any], None], tlog: TlogWriter | None,
                 signing: SigningKey | None = None, delay: LinkDelay | None = None,
                 delay_in: LinkDelay | None = None) -> None:
        self.name = name
        self.link_id = link_id  # MAVLink signing link id: one per link of this vehicle
        self.remote = remote  # the partner once latched; before that where PX4 would send
        self.latched = partner == "remote"
        self.streams = streams
        self.stats = ParseStats()
        self.check = SignatureCheck(signing or SigningKey())
        self.from_others = 0  # accepted messages from a sender that is not the partner
        self.sent = 0
        self.send_errors = 0
        self.stale_setpoints = 0  # setpoints dropped because they queued up during a stall
        self.stall_check: StallCheck | None = None
        self._encoder = mav.MAVLink(None, srcSystem=system_id, srcComponent=mav.MAV_COMP_ID_AUTOPILOT1)
        self._on_message = on_message
        self._tlog = tlog
        self._delays = (delay, delay_in)
        self._out: DelayedQueue[bytes] | None = None  # the emulated latency, each way
        self._in: DelayedQueue[tuple[bytes, Address]] | None = None
        self._sock: socket.socket | None = None
        self._transport: asyncio.DatagramTransport | None = None
        self._loop: asyncio.AbstractEventLoop | None = None

    async def open(self, sock: socket.socket) -> None:
        """Serve on a bound socket (open_socket)."""
        self._sock = sock
        self._loop = asyncio.get_running_loop()
        out, into = self._delays
        if out is not None:
            self._out = DelayedQueue(out, self._loop, self._transmit)
        if into is not None:
            self._in = DelayedQueue(into, self._loop, lambda item: self._receive(*item))
        await self._loop.create_datagram_endpoint(lambda: self, sock=sock)

    @property
    def delay_drops(self) -> int:
        """Packets dropped because the emulated link had MAX_QUEUED in flight already."""
        return sum(q.dropped for q in (self._out, self._in) if q is not None)

    # asyncio protocol ------------------------------------------------------------
    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self._transport = transport  # type: ignore[assignment]  # a datagram transport here

    def datagram_received(self, data: bytes, addr: Address) -> None:
        if self._in is not None:
            self._in.put((data, addr))
        else:
            self._receive(data, addr)

    def _receive(self, data: bytes, addr: Address) -> None:
        if self.stall_check is not None and self.stall_check(self, data, addr):
            return  # the process was stalled: the server drained this and the queued ones
        for msg in self._accept(data, addr):
            self.dispatch(msg)

    def error_received(self, exc: Exception) -> None:
        # ICMP port unreachable while nobody listens yet: normal for a SITL before its client
        self.send_errors += 1

    # receiving -------------------------------------------------------------------
    def _accept(self, data: bytes, addr: Address) -> list[Any]:
        """The messages of one datagram that may be acted on; latches the partner."""
        good = []
        for msg in parse_datagram(data, self.stats):
            if self._tlog is not None:
                self._tlog.write(bytes(msg.get_msgbuf()))
            reason = self.check.refusal(msg)
            if reason is None:
                good.append(msg)
            elif self.check.refused[reason] in (1, 10, 100, 1000, 10_000):  # not a flood
                log.warning("%s link: %s %s from %s:%d refused (signing); %d so far",
                            self.name, reason, msg.get_type(), addr[0], addr[1],
                            self.check.refused[reason])
        if not good:
            return good
        sender = (addr[0], addr[1])
        if not self.latched:
            self.remote, self.latched = sender, True
            log.info("%s link: partner %s:%d (kept until exit, as PX4)", self.name, *sender)
        elif sender != self.remote:
            self.from_others += len(good)
        return good

    def dispatch(self, msg: Any) -> None:
        try:
            self._on_message(self, msg)
        except Exception:  # one bad message must not stop the flight controller
            self.stats.errors += 1
            log.exception("%s link: handling %s failed", self.name, msg.get_type())

    def _queued(self, first: tuple[bytes, Address] | None,
                budget_s: float) -> Iterator[tuple[bytes, Address]]:
        if first is not None:
            yield first
        if self._in is not None:  # in flight on the emulated link: as stale as the rest
            yield from self._in.take_all()
        deadline = time.monotonic() + budget_s
        for _ in range(MAX_DRAIN):
            if self._sock is None or time.monotonic() >= deadline:
                return
            try:
                data, addr = self._sock.recvfrom(_UDP_MAX)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # ICMP errors surface here too; the queue may hold more
                continue
            yield data, addr

    def drain(self, first: tuple[bytes, Address] | None = None,
              budget_s: float | None = None) -> tuple[int, Any]:
        """Handle what queued up while the process stood still, setpoints aside: at most
        MAX_DRAIN datagrams, for at most budget_s wall seconds.

        Returns the number of datagrams read and the newest setpoint message among them (None
        if there was none): the server decides whether it is still fresh enough to apply.
        """
        count, newest = 0, None
        budget = DRAIN_BUDGET_S if budget_s is None else budget_s
        for data, addr in self._queued(first, budget):
            count += 1
            for msg in self._accept(data, addr):
                if msg.get_type() in SETPOINT_MESSAGES:
                    if newest is not None:
                        self.stale_setpoints += 1
                    newest = msg
                else:
                    self.dispatch(msg)
        return count, newest

    # sending ---------------------------------------------------------------------
    def send(self, msg: Any) -> None:
        if self._transport is None or self._transport.is_closing():
            return
        enc = self._encoder
        key = self.check.key
        enc.signing.sign_outgoing = key.key is not None
        if key.key is not None:  # as PX4: with a key, every outgoing message is signed
            enc.signing.secret_key = key.key
            enc.signing.link_id = self.link_id
            enc.signing.timestamp = key.next_timestamp()
        packet = msg.pack(enc)
        enc.seq = (enc.seq + 1) % 256  # pack() does not advance it
        if self._out is None:
            self._transmit(packet)
        else:
            self._out.put(packet)

    def _transmit(self, packet: bytes) -> None:
        if self._transport is None or self._transport.is_closing():
            return
        try:
            self._transport.sendto(packet, self.remote)
        except OSError:
            self.send_errors += 1
            return
        self.sent += 1
        if self._tlog is not None:
            self._tlog.write(packet)

    def close(self) -> None:
        for queue in (self._out, self._in):
            if queue is not None:
                queue.close()
        if self._transport is not None:
            self._transport.close()
        elif self._sock is not None:
            self._sock.close()
