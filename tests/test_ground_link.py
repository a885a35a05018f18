"""GroundLink as an async context manager, without a broker (nothing listens on port 1)."""

from __future__ import annotations

import asyncio
import time

import pytest

from companion.ground.mqtt import GroundLink, MqttConfig


async def test_entering_starts_the_task_and_leaving_closes_and_cancels_it() -> None:
    async with GroundLink(MqttConfig(host="127.0.0.1", port=1, queue_size=5)) as ground:
        task = ground.task
        assert task is not None
        assert task.get_name() == "mqtt"
        for i in range(20):
            ground.publish("telemetry", {"i": i})  # never waits, the broker being away
        await asyncio.sleep(0.1)
        assert not task.done()
        start = time.monotonic()
    assert time.monotonic() - start < 3.0  # close() gives up on the queue after 2 s
    assert task.cancelled()
    assert ground.task is None
    assert ground.sent == 0
    assert ground.dropped == 16  # 20 telemetry, then `offline` on the way out, into 5 slots


async def test_an_error_inside_still_cancels_the_task() -> None:
    ground = GroundLink(MqttConfig(host="127.0.0.1", port=1))
    started: list[asyncio.Task[None] | None] = []

    async def fail_inside() -> None:
        async with ground:
            started.append(ground.task)
            raise KeyError("inside")

    with pytest.raises(KeyError, match="inside"):
        await fail_inside()
    task = started[0]
    assert task is not None
    assert task.cancelled()
