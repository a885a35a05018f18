"""The ground link over MQTT (aiomqtt): state, events and commands, off unless configured.

Topics, under `{prefix}/v1/{vehicle_id}/`:
  telemetry  fixed rate, QoS 0: pose, setpoint, prediction, deviation
  status     retained, QoS 1: online / offline (the last will, if the link dies)
  events     QoS 1: flight stages, relearns, invalidations, fallbacks, failsafes
  cmd        in: hold, land, abort; subscribed only when commands are enabled; a command must
             be fresh, in sequence and bounded (and signed, with a key): companion.ground.commands
Payloads are strict JSON objects (RFC 8259: a value that is not finite is null, never NaN or
Infinity, which JavaScript's JSON.parse refuses) in SI units with `t` (Unix time, s) and `seq`
(per topic kind), the last will included: its `t` and `seq` are those of its registration, at
each connect, just before that connection's `online` message.

The flight reads commands from one cell, at any phase: `take_command()` (the latest accepted
command, or None; taking it clears it) and `next_command()` (waits for one). Commands accepted
before the flight looks are not lost, and a later one replaces an earlier one not yet taken.
The listener never ends on a bad message: each is checked in a try, and should the listener
itself fail it is logged and started again on the same connection.

A broker that is down or flapping never touches the flight: `publish` only puts into a bounded
queue (the oldest message is dropped when it is full, and counted), and one background task
connects, drains the queue and reconnects with exponential backoff.

`async with GroundLink(cfg) as ground:` starts that task (`ground.task`) and, on the way out,
says offline (`close`) and cancels it; `run()` as a task of one's own and `close()` do the same.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import math
import ssl
import time
from dataclasses import dataclass, field
from types import TracebackType
from typing import Any

import aiomqtt
from paho.mqtt.packettypes import PacketTypes
from paho.mqtt.properties import Properties

from companion.ground.commands import CommandCheck, CommandPolicy, Refused, load_policy

log = logging.getLogger("companion.ground")
MAX_QUEUED_COMMANDS = 64  # incoming messages aiomqtt holds for the listener (a flood is dropped)
PACKET_OVERHEAD = 1024  # bytes of an MQTT PUBLISH beyond its payload: topic, properties, header
KINDS = {"telemetry": (0, False), "status": (1, True), "events": (1, False)}  # QoS, retain


@dataclass(frozen=True)
class MqttConfig:
    host: str
    port: int = 1883
    prefix: str = "meta-tracking"
    vehicle_id: str = "vehicle"
    username: str | None = None
    password: str | None = None
    tls: bool = False
    ca_file: str | None = None
    telemetry_hz: float = 5.0
    commands: bool = False  # subscribe to {prefix}/v1/{id}/cmd and obey hold/land/abort there
    key: bytes | None = None  # shared HMAC-SHA256 key: only commands signed with it are obeyed
    policy: CommandPolicy = field(default_factory=load_policy)  # params/ground.yaml
    queue_size: int = 1000
    backoff_max_s: float = 8.0

    def topic(self, kind: str) -> str:
        return f"{self.prefix}/v1/{self.vehicle_id}/{kind}"


def strict_json(body: dict[str, Any]) -> bytes:
    """`body` as strict JSON: arrays as lists, non-finite floats as null (allow_nan=False
    then proves none is left), anything else unknown as its text."""
    return json.dumps(_finite(body), allow_nan=False).encode()


def _finite(o: Any) -> Any:
    if isinstance(o, float):
        return o if math.isfinite(o) else None
    if o is None or isinstance(o, bool | int | str):
        return o
    if isinstance(o, dict):
        return {str(k): _finite(v) for k, v in o.items()}
    if isinstance(o, list | tuple):
        return [_finite(v) for v in o]
    if hasattr(o, "tolist"):  # numpy arrays and scalars
        return _finite(o.tolist())
    return str(o)


def tls_params(cfg: MqttConfig) -> aiomqtt.TLSParameters | None:
    if not cfg.tls:
        return None
    return aiomqtt.TLSParameters(ca_certs=cfg.ca_file, cert_reqs=ssl.CERT_REQUIRED)


def _protocol_failure(exc: Exception) -> bool:
    """The broker was reached but did not accept the CONNECT: a 3.1.1-only broker refuses an
    MQTT 5 one ("unsupported protocol version") or never answers it (amqtt: a timeout). A
    broker that is down (connection refused) is not a reason to change versions."""
    text = str(exc).lower()
    return isinstance(exc, aiomqtt.MqttError) and ("protocol" in text or "timed out" in text)


@dataclass
class Backoff:
    """Retry delays (s): doubling from `first_s` up to `max_s`; `reset()` after a connection
    that held, so that a broker restart mid-flight is retried within a second, not after the
    delay an earlier outage grew to."""
    first_s: float = 0.25
    max_s: float = 8.0
    _next_s: float = field(default=0.0, init=False)

    def __post_init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self._next_s = self.first_s

    def next(self) -> float:
        delay, self._next_s = self._next_s, min(self._next_s * 2, self.max_s)
        return delay


@dataclass
class GroundLink:
    cfg: MqttConfig
    dropped: int = 0  # messages lost to a full queue while the broker was away
    sent: int = 0
    connects: int = 0
    listener_restarts: int = 0  # the command listener failed and was started again
    mqtt5: bool = True  # MQTT 5 (its packet bound) unless the broker never accepted it
    _queue: asyncio.Queue[tuple[str, bytes]] = field(init=False)
    _seq: dict[str, int] = field(default_factory=dict)
    _check: CommandCheck = field(init=False)
    _command: str | None = None  # the latest accepted command not yet taken by the flight
    _wanted: asyncio.Event = field(default_factory=asyncio.Event)
    task: asyncio.Task[None] | None = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        self._queue = asyncio.Queue(maxsize=self.cfg.queue_size)
        self._check = CommandCheck(self.cfg.vehicle_id, self.cfg.policy, self.cfg.key)

    async def __aenter__(self) -> GroundLink:
        self.task = asyncio.create_task(self.run(), name="mqtt")
        return self

    async def __aexit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                        tb: TracebackType | None) -> None:
        task, self.task = self.task, None
        if task is None:
            return
        try:
            await self.close()
        finally:
            task.cancel()
            await asyncio.gather(task, return_exceptions=True)

    def take_command(self) -> str | None:
        """The latest accepted command not yet taken (and clear it), or None. Never waits."""
        command, self._command = self._command, None
        self._wanted.clear()
        return command

    async def next_command(self) -> str:
        """Wait for an accepted command and take it."""
        while True:
            await self._wanted.wait()
            command = self.take_command()
            if command is not None:
                return command

    def publish(self, kind: str, body: dict[str, Any]) -> None:
        """Queue a message; never waits, never raises (a full queue drops its oldest)."""
        item = (kind, self._stamped(kind, body))
        while True:
            try:
                self._queue.put_nowait(item)
                return
            except asyncio.QueueFull:
                with contextlib.suppress(asyncio.QueueEmpty):
                    self._queue.get_nowait()
                    self.dropped += 1

    def _stamped(self, kind: str, body: dict[str, Any]) -> bytes:
        """The payload: `t` (now, Unix s) and the kind's next `seq` first, strict JSON."""
        seq = self._seq.get(kind, 0)
        self._seq[kind] = seq + 1
        return strict_json({"t": time.time(), "seq": seq, **body})

    def event(self, name: str, **details: Any) -> None:
        self.publish("events", {"event": name, **details})

    async def run(self) -> None:
        """Connect, publish, listen; reconnect with backoff. Returns only when cancelled."""
        backoff = Backoff(max_s=self.cfg.backoff_max_s)
        while True:
            connects = self.connects
            try:
                await self._session()
            except asyncio.CancelledError:
                raise
            except Exception as exc:  # aiomqtt.MqttError and socket errors alike
                if self.connects == 0 and _protocol_failure(exc):
                    self.mqtt5 = not self.mqtt5  # never connected yet: try the other version
                if self.connects > connects:
                    backoff.reset()  # a link that held: a broker restart is retried at once
                log.info("mqtt %s:%d: %s; retrying", self.cfg.host, self.cfg.port, exc)
            await asyncio.sleep(backoff.next())  # _session only ever ends by raising

    async def _session(self) -> None:
        c = self.cfg
        # the broker publishes the will later, if this connection dies: its t is now
        will = aiomqtt.Will(c.topic("status"), self._stamped("status", {
            "state": "offline", "will": True}), 1, True)
        # MQTT 5 lets the client state the largest packet it accepts: the broker then drops a
        # larger command instead of sending it (200 MB took the loop 3 s just to receive)
        v5 = self.mqtt5
        async with aiomqtt.Client(c.host, c.port, username=c.username, password=c.password,
                                  tls_params=tls_params(c), will=will, keepalive=5,
                                  identifier=f"companion-{c.vehicle_id}",
                                  max_queued_incoming_messages=MAX_QUEUED_COMMANDS,
                                  protocol=aiomqtt.ProtocolVersion.V5 if v5 else None,
                                  properties=self._connect_properties() if v5 else None) as client:
            self.connects += 1
            if not v5 and self.connects == 1:
                log.warning("mqtt %s:%d: MQTT 3.1.1 only: commands are bounded only once "
                            "received (set the broker's max_packet_size)", c.host, c.port)
            await client.publish(c.topic("status"), self._stamped("status", {"state": "online"}),
                                 qos=1, retain=True)
            if c.commands:  # without commands the topic is not even subscribed
                await client.subscribe(c.topic("cmd"), qos=1)
            # The listener runs with or without commands: its message stream is what ends, with
            # MqttError, when the connection does. A QoS 1 publish alone would wait out aiomqtt's
            # 10 s for a PUBACK from a broker already gone, and hold the reconnection back
            # (measured: test_ground_reconnect.py).
            tasks = [asyncio.create_task(self._drain(client), name="mqtt-publish"),
                     asyncio.create_task(self._listen(client), name="mqtt-commands")]
            try:
                done, _ = await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
                for task in done:
                    task.result()  # the connection's error: reconnect
                raise aiomqtt.MqttError("the broker ended the message stream")
            finally:
                for task in tasks:
                    task.cancel()
                await asyncio.gather(*tasks, return_exceptions=True)

    def _connect_properties(self) -> Properties:
        p = Properties(PacketTypes.CONNECT)  # type: ignore[no-untyped-call]
        p.MaximumPacketSize = self.cfg.policy.max_payload_bytes + PACKET_OVERHEAD
        return p

    async def _drain(self, client: aiomqtt.Client) -> None:
        c = self.cfg
        while True:
            kind, payload = await self._queue.get()
            qos, retain = KINDS.get(kind, (0, False))
            try:
                await client.publish(c.topic(kind), payload, qos=qos, retain=retain)
            except BaseException:  # the connection's error, or its end seen by the listener
                self._requeue(kind, payload)  # not lost with the connection (at least once)
                raise
            self.sent += 1
            # A cancel that lands as the publish completes can be swallowed on the way (3.11's
            # wait_for returns the result instead): the task then waited on an empty queue
            # "cancelling" for ever and fly() never returned (measured, test_mqtt.py, 3 of 4
            # runs of the file with telemetry in every phase). Honour it here.
            task = asyncio.current_task()
            if task is not None and task.cancelling():
                raise asyncio.CancelledError

    def _requeue(self, kind: str, payload: bytes) -> None:
        with contextlib.suppress(asyncio.QueueFull):
            self._queue.put_nowait((kind, payload))

    async def _listen(self, client: aiomqtt.Client) -> None:
        """Every message on cmd, checked; a failure of the listener itself (never expected: the
        check is in a try) is logged and the listener started again. Returns when the
        connection's message stream ends; raises MqttError when the connection fails."""
        while True:
            try:
                async for message in client.messages:
                    self._on_command(message)
                return
            except (aiomqtt.MqttError, asyncio.CancelledError):
                raise
            except Exception:
                self.listener_restarts += 1
                log.exception("ground command listener failed; starting it again")
                self.event("command_refused", reason="the command listener failed; restarted")
                await asyncio.sleep(0.1)  # a failure that repeats does not spin

    def _on_command(self, message: aiomqtt.Message) -> None:
        if not self.cfg.commands:
            return  # nothing is subscribed then; a stray message is not a command
        raw = message.payload  # not copied: the check refuses an oversized one by its length
        payload = raw if isinstance(raw, bytes | bytearray) else str(raw).encode()
        try:
            if message.retain:  # an old command left on the broker: never obeyed
                raise Refused("a retained message (published before this companion listened)")
            command, seq = self._check.check(payload, time.time())
        except Refused as exc:
            log.warning("ground command refused: %s", exc)
            self.event("command_refused", reason=str(exc)[:300])
            return
        except Exception as exc:  # anything else, a RecursionError included: refused, logged
            log.exception("ground command could not be checked")
            self.event("command_refused", reason=f"could not be checked: {type(exc).__name__}")
            return
        log.info("ground command accepted: %s (seq %d)", command, seq)
        self.event("command_accepted", command=command, seq=seq)
        self._command = command
        self._wanted.set()

    async def close(self, timeout_s: float = 2.0) -> None:
        """Say offline (retained) if the broker is there; give up after timeout_s."""
        self.publish("status", {"state": "offline"})
        deadline = time.monotonic() + timeout_s
        # polling: the queue has no "drained" event, and this runs once, at the end
        while not self._queue.empty() and time.monotonic() < deadline:  # noqa: ASYNC110
            await asyncio.sleep(0.05)
