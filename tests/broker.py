"""A real MQTT broker on loopback for tests, started and stopped here: Debian's mosquitto, or
amqtt from PyPI where mosquitto is absent (or MQTT_TEST_BROKER=amqtt asks for it)."""

from __future__ import annotations

import asyncio
import json
import os
import shutil
import socket
import subprocess
import sys
import time
from collections.abc import AsyncIterator, Iterator
from contextlib import asynccontextmanager, contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import aiomqtt


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def mosquitto_exe() -> str | None:
    exe = shutil.which("mosquitto") or "/usr/sbin/mosquitto"
    return exe if Path(exe).exists() and os.environ.get("MQTT_TEST_BROKER") != "amqtt" else None


@dataclass
class Broker:
    port: int
    conf: Path
    proc: subprocess.Popen[bytes] | None = None
    kind: str = "mosquitto"

    def start(self) -> None:
        if self.kind == "mosquitto":
            cmd = [str(mosquitto_exe()), "-c", str(self.conf)]
        else:  # amqtt's console script lives beside this interpreter
            cmd = [str(Path(sys.executable).with_name("amqtt")), "-c", str(self.conf)]
        self.proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", self.port)) == 0:
                    return
            time.sleep(0.05)
        raise RuntimeError(f"{self.kind} did not listen on {self.port}")

    def kill(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


@contextmanager
def mosquitto(tmp: Path) -> Iterator[Broker]:
    port = free_port()
    if mosquitto_exe() is not None:
        conf = tmp / "mosquitto.conf"
        conf.write_text(f"listener {port} 127.0.0.1\nallow_anonymous true\npersistence false\n")
        b = Broker(port, conf)
    else:
        conf = tmp / "amqtt.yaml"
        conf.write_text(
            f"listeners:\n  default:\n    type: tcp\n    bind: 127.0.0.1:{port}\n"
            "plugins:\n  amqtt.plugins.authentication.AnonymousAuthPlugin:\n"
            "    allow_anonymous: true\n")
        b = Broker(port, conf, kind="amqtt")
    b.start()
    try:
        yield b
    finally:
        b.kill()


@asynccontextmanager
async def listening(port: int, topic: str) -> AsyncIterator[list[tuple[float, str, Any]]]:
    """Every message on `topic` (wildcards allowed): (arrival time, topic, decoded JSON)."""
    seen: list[tuple[float, str, Any]] = []

    async def run() -> None:
        while True:
            try:
                async with aiomqtt.Client("127.0.0.1", port, identifier="test-ground") as c:
                    await c.subscribe(topic, qos=1)
                    async for m in c.messages:
                        raw = m.payload
                        text = raw.decode() if isinstance(raw, bytes | bytearray) else str(raw)
                        seen.append((time.monotonic(), str(m.topic), json.loads(text)))
            except aiomqtt.MqttError:
                await asyncio.sleep(0.2)  # the broker is being restarted

    task = asyncio.create_task(run())
    await asyncio.sleep(0.3)
    try:
        yield seen
    finally:
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)
