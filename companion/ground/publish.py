"""`companion command`: send one well-formed ground command and report the vehicle's answer.

The command carries the current time and the microsecond clock as its seq (greater than any
earlier one from this or another ground station with a sane clock), is signed when a key is
given, is published with QoS 1 and never retained; then the vehicle's events topic is read for
its command_accepted (this seq) or command_refused, for at most `wait_s`.
"""

from __future__ import annotations

import asyncio
import time
from dataclasses import dataclass

import aiomqtt

from companion.bounded import BoundError, loads
from companion.ground.commands import encode
from companion.ground.mqtt import MqttConfig, tls_params

MAX_EVENT_BYTES = 64 * 1024


@dataclass(frozen=True)
class Answer:
    accepted: bool | None  # None: no answer within the wait
    text: str
    seq: int


async def send_command(cfg: MqttConfig, command: str, wait_s: float = 5.0) -> Answer:
    t = time.time()
    seq = time.time_ns() // 1000
    payload = encode(command, cfg.vehicle_id, t, seq, cfg.key)
    async with aiomqtt.Client(cfg.host, cfg.port, username=cfg.username, password=cfg.password,
                              tls_params=tls_params(cfg),
                              identifier=f"ground-{cfg.vehicle_id}-{seq}") as client:
        await client.subscribe(cfg.topic("events"), qos=1)
        await client.publish(cfg.topic("cmd"), payload, qos=1, retain=False)
        try:
            async with asyncio.timeout(wait_s):
                async for message in client.messages:
                    answer = _answer(message.payload, seq)
                    if answer is not None:
                        return answer
        except TimeoutError:
            pass
    return Answer(None, f"no answer from {cfg.vehicle_id} within {wait_s:g} s (is it flying "
                  "with --mqtt-commands, on this broker and prefix?)", seq)


def _answer(raw: object, seq: int) -> Answer | None:
    if not isinstance(raw, bytes | bytearray):
        return None
    try:
        doc = loads(bytes(raw), "event", max_bytes=MAX_EVENT_BYTES, max_depth=8)
    except BoundError:
        return None
    if not isinstance(doc, dict):
        return None
    if doc.get("event") == "command_accepted" and doc.get("seq") == seq:
        return Answer(True, f"accepted: {doc.get('command')}", seq)
    if doc.get("event") == "command_refused":
        return Answer(False, f"refused: {doc.get('reason')}", seq)
    return None
