"""The ground link against a real broker (mosquitto on loopback) during SITL flights."""

from __future__ import annotations

import asyncio
import time
from pathlib import Path
from typing import Any

import aiomqtt
import pytest

from companion.flight.fly import FlightConfig, fly
from companion.ground.commands import encode
from companion.ground.mqtt import GroundLink, MqttConfig
from companion.mission import load_mission
from tests.broker import listening, mosquitto
from tests.support import sitl_process

pytestmark = pytest.mark.mavlink
ROOT = Path(__file__).resolve().parents[1]
SPEED = 2.0  # simulated s per wall s: at 3-4 a loaded CI machine starved COM_OF_LOSS_T (1 s simulated)


async def send_command(port: int, vehicle: str, command: str) -> None:
    async with aiomqtt.Client("127.0.0.1", port, identifier="test-commander") as c:
        await c.publish(f"meta-tracking/v1/{vehicle}/cmd",
                        encode(command, vehicle, time.time(), time.time_ns() // 1000), qos=1)


async def mission_started(seen: list[tuple[float, str, Any]], timeout_s: float = 60.0) -> None:
    """Until the companion's `stage: mission` event arrives (messages land in `seen`)."""
    deadline = time.monotonic() + timeout_s
    while not any(e.get("stage") == "mission" for e in kinds(seen, "events")):
        assert time.monotonic() < deadline, "no mission stage event"
        await asyncio.sleep(0.05)


def kinds(seen: list[tuple[float, str, Any]], kind: str) -> list[Any]:
    return [body for _, topic, body in seen if topic.endswith("/" + kind)]


async def test_state_and_events_reach_the_ground_and_survive_a_broker_restart(
        tmp_path: Path) -> None:
    mission = load_mission(ROOT / "missions" / "paper-slalom.yaml")
    with mosquitto(tmp_path) as broker, sitl_process(speed=SPEED) as sitl:
        mqtt = MqttConfig(host="127.0.0.1", port=broker.port, vehicle_id="uav1",
                          telemetry_hz=5.0)
        async with listening(broker.port, "meta-tracking/v1/uav1/#") as seen:
            cfg = FlightConfig(url=sitl.mavsdk_url, mission=mission, method="none",
                               log_dir=tmp_path, time_scale=SPEED, mqtt=mqtt)
            flight = asyncio.create_task(fly(cfg))
            # kill the broker two (wall) seconds into the mission and bring it back one later
            await mission_started(seen)
            await asyncio.sleep(2.0)
            broker.kill()
            killed = time.monotonic()
            await asyncio.sleep(1.0)
            broker.start()
            result = await flight
            await asyncio.sleep(0.5)
    assert result.ended_by == "mission"
    telemetry = kinds(seen, "telemetry")
    assert len(telemetry) >= 30  # 5 Hz over 11 s of mission, minus what the outage cost
    seqs = [t["seq"] for t in telemetry]
    assert seqs == sorted(seqs)
    assert {"position_m", "setpoint_m", "prediction_m", "deviation_m"} <= set(telemetry[0])
    after = [t for (at, topic, t) in seen if topic.endswith("/telemetry") and at > killed + 1.0]
    assert after, "telemetry did not resume after the broker came back"
    stages = [e["stage"] for e in kinds(seen, "events") if e["event"] == "stage"]
    assert stages[:3] == ["connected", "offboard", "mission"] or "mission" in stages
    assert "ended" in stages  # queued while the broker was down or sent after: not lost
    assert kinds(seen, "status")[0]["state"] == "online"


async def test_a_land_command_is_obeyed_only_when_commands_are_enabled(tmp_path: Path) -> None:
    mission = load_mission(ROOT / "missions" / "paper-slalom.yaml")
    results = {}
    with mosquitto(tmp_path) as broker, sitl_process(speed=SPEED) as sitl:
        for enabled in (False, True):
            mqtt = MqttConfig(host="127.0.0.1", port=broker.port, vehicle_id="uav2",
                              commands=enabled)
            async with listening(broker.port, "meta-tracking/v1/uav2/events") as seen:
                cfg = FlightConfig(url=sitl.mavsdk_url, mission=mission, method="none",
                                   log_dir=tmp_path / str(enabled), time_scale=SPEED, mqtt=mqtt)
                flight = asyncio.create_task(fly(cfg))
                await mission_started(seen)
                await asyncio.sleep(1.0)
                await send_command(broker.port, "uav2", "land")
                results[enabled] = (await flight, list(kinds(seen, "events")))
    refused, events_refused = results[False]
    assert refused.ended_by == "mission"  # the whole mission was flown
    # without --mqtt-commands the cmd topic is not subscribed: the land was never even read
    assert not any(e["event"].startswith("command_") for e in events_refused)
    obeyed, events_obeyed = results[True]
    assert obeyed.ended_by == "ground: land"
    assert obeyed.steps < refused.steps / 2  # it landed early
    assert any(e["event"] == "command_accepted" for e in events_obeyed)


async def test_a_dead_broker_never_blocks_and_the_queue_stays_bounded() -> None:
    ground = GroundLink(MqttConfig(host="127.0.0.1", port=1, queue_size=50))  # nothing listens
    task = asyncio.create_task(ground.run())
    start = time.perf_counter()
    for i in range(500):
        ground.publish("telemetry", {"i": i})
    spent = time.perf_counter() - start
    await asyncio.sleep(0.3)
    task.cancel()
    await asyncio.gather(task, return_exceptions=True)
    assert ground.dropped == 450
    assert ground.sent == 0
    assert spent < 1.0  # 500 publishes, no waiting on the network
