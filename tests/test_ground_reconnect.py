"""The ground link notices a broker that died with a QoS 1 message unacknowledged, and comes
back as soon as the broker does: a real mosquitto (or amqtt) on loopback, stopped and killed."""

from __future__ import annotations

import asyncio
import os
import signal
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from companion.ground.mqtt import Backoff, GroundLink, MqttConfig
from tests.broker import mosquitto

pytestmark = pytest.mark.mavlink  # a broker subprocess, like the flight tests


async def wait_until(cond: Callable[[], bool], timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not cond():
        assert time.monotonic() < deadline, what
        await asyncio.sleep(0.05)


async def test_a_broker_killed_with_an_event_unacknowledged_is_left_and_reconnected(
        tmp_path: Path) -> None:
    with mosquitto(tmp_path) as broker:
        cfg = MqttConfig(host="127.0.0.1", port=broker.port, vehicle_id="uav9")
        async with GroundLink(cfg) as ground:
            ground.event("stage", stage="connected")
            await wait_until(lambda: ground.sent == 1, 10.0, "never connected")
            assert broker.proc is not None
            os.kill(broker.proc.pid, signal.SIGSTOP)  # the PUBACK of what follows never comes
            ground.event("relearn", n=1)
            await asyncio.sleep(0.3)
            broker.kill()  # SIGKILL ends a stopped process too: the socket closes
            ground.event("stage", stage="ended")  # queued while the broker is away
            await asyncio.sleep(0.5)
            broker.start()
            # aiomqtt waits 10 s for a PUBACK by itself; the link must not: the connection's
            # end is its own signal (and the retries start short again after a connection)
            await wait_until(lambda: ground.connects == 2, 6.0,
                             "not reconnected within 6 s of the broker's return")
            # the unacknowledged event is sent again, the queued one after it: none lost
            await wait_until(lambda: ground.sent == 3, 6.0, "the events did not all arrive")
            assert ground.dropped == 0


def test_the_backoff_doubles_to_its_cap_and_starts_short_again_after_a_connection() -> None:
    b = Backoff(first_s=0.25, max_s=2.0)
    assert [b.next() for _ in range(6)] == [0.25, 0.5, 1.0, 2.0, 2.0, 2.0]
    b.reset()
    assert b.next() == 0.25
