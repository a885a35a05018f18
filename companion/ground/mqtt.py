"""The ground link over MQTT (aiomqtt): state, events and commands, off unless configured.

Topics, under `{prefix}/v1/{vehicle_id}/`:
  telemetry  fixed rate, QoS 0: pose, setpoint, prediction, deviation
  status     retained, QoS 1: online / offline (the last will, if the link dies)
  events     QoS 1: flight stages, relearns, invalidations, fallbacks, failsafes
  cmd        in: hold, land, abort; obeyed only when commands are enabled, else refused
Payloads are JSON objects in SI units with `t` (Unix time, s) and `seq` (per topic kind).

A broker that is down or flapping never touches the flight: `publish` only puts into a bounded
queue (the oldest message is dropped when it is full, and counted), and one background task
connects, drains the queue and reconnects with exponential backoff.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import ssl
import time
from dataclasses import dataclass, field
from typing import Any

import aiomqtt

log = logging.getLogger("companion.ground")
COMMANDS = ("hold", "land", "abort")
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
    commands: bool = False  # obey hold/land/abort from {prefix}/v1/{id}/cmd
    queue_size: int = 1000
    backoff_max_s: float = 8.0

    def topic(self, kind: str) -> str:
        return f"{self.prefix}/v1/{self.vehicle_id}/{kind}"


@dataclass
class GroundLink:
    cfg: MqttConfig
    dropped: int = 0  # messages lost to a full queue while the broker was away
    sent: int = 0
    connects: int = 0
    commands: asyncio.Queue[str] = field(default_factory=asyncio.Queue)
    _queue: asyncio.Queue[tuple[str, bytes]] = field(init=False)
    _seq: dict[str, int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self._queue = asyncio.Queue(maxsize=self.cfg.queue_size)

    def publish(self, kind: str, body: dict[str, Any]) -> None:
        """Queue a message; never waits, never raises (a full queue drops its oldest)."""
        seq = self._seq.get(kind, 0)
        self._seq[kind] = seq + 1
        payload = json.dumps({"t": time.time(), "seq": seq, **body},
                             default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o))
        item = (kind, payload.encode())
        while True:
            try:
                self._queue.put_nowait(item)
                return
            except asyncio.QueueFull:
                with contextlib.suppress(asyncio.QueueEmpty):
                    self._queue.get_nowait()
                    self.dropped += 1

    def event(self, name: str, **details: Any) -> None:
        self.publish("events", {"event": name, **details})

    async def run(self) -> None:
        """Connect, publish, listen; reconnect with backoff. Returns only when cancelled."""
        delay = 0.25
        while True:
            try:
                await self._session()
            except asyncio.CancelledError:
                raise
            except Exception as exc:  # aiomqtt.MqttError and socket errors alike
                log.info("mqtt %s:%d: %s; retrying in %.1f s", self.cfg.host, self.cfg.port, exc,
                         delay)
            await asyncio.sleep(delay)
            delay = min(delay * 2, self.cfg.backoff_max_s)

    def _tls(self) -> aiomqtt.TLSParameters | None:
        if not self.cfg.tls:
            return None
        return aiomqtt.TLSParameters(ca_certs=self.cfg.ca_file, cert_reqs=ssl.CERT_REQUIRED)

    async def _session(self) -> None:
        c = self.cfg
        will = aiomqtt.Will(c.topic("status"), json.dumps({"state": "offline"}).encode(), 1, True)
        async with aiomqtt.Client(c.host, c.port, username=c.username, password=c.password,
                                  tls_params=self._tls(), will=will, keepalive=5,
                                  identifier=f"companion-{c.vehicle_id}") as client:
            self.connects += 1
            await client.publish(c.topic("status"), json.dumps(
                {"t": time.time(), "state": "online"}).encode(), qos=1, retain=True)
            await client.subscribe(c.topic("cmd"), qos=1)
            listener = asyncio.create_task(self._listen(client))
            try:
                while True:
                    kind, payload = await self._queue.get()
                    qos, retain = KINDS.get(kind, (0, False))
                    try:
                        await client.publish(c.topic(kind), payload, qos=qos, retain=retain)
                    except Exception:
                        self._requeue(kind, payload)  # not lost with the connection
                        raise
                    self.sent += 1
            finally:
                listener.cancel()
                await asyncio.gather(listener, return_exceptions=True)

    def _requeue(self, kind: str, payload: bytes) -> None:
        with contextlib.suppress(asyncio.QueueFull):
            self._queue.put_nowait((kind, payload))

    async def _listen(self, client: aiomqtt.Client) -> None:
        async for message in client.messages:
            raw = message.payload
            text = raw.decode(errors="replace") if isinstance(raw, bytes | bytearray) else str(raw)
            try:
                doc = json.loads(text)
                name = doc.get("command") if isinstance(doc, dict) else doc
            except json.JSONDecodeError:
                name = text.strip()
            if name not in COMMANDS:
                self.event("command_refused", command=str(name)[:40], reason="unknown command")
            elif not self.cfg.commands:
                self.event("command_refused", command=name, reason="commands are disabled")
            else:
                self.event("command_accepted", command=name)
                self.commands.put_nowait(str(name))

    async def close(self, timeout_s: float = 2.0) -> None:
        """Say offline (retained) if the broker is there; give up after timeout_s."""
        self.publish("status", {"state": "offline"})
        deadline = time.monotonic() + timeout_s
        # polling: the queue has no "drained" event, and this runs once, at the end
        while not self._queue.empty() and time.monotonic() < deadline:  # noqa: ASYNC110
            await asyncio.sleep(0.05)
