"""The flight as a pilot watches it: strict-JSON telemetry in every phase over a real broker,
the autopilot's reasons in the companion's errors, and a path below the ground that ends on
the ground in Hold, the next flight flying."""

from __future__ import annotations

import asyncio
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import AsyncIterator, Callable
from contextlib import asynccontextmanager
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import aiomqtt
import pytest
from pymavlink.dialects.v20 import common as mav

from companion.flight import fly as fly_module
from companion.flight.fly import FlightConfig, FlightEnded, FlightError, fly
from companion.ground.mqtt import MqttConfig
from companion.mission import Mission, load_mission
from sitl.mavlink.modes import FlightMode
from tests.broker import mosquitto
from tests.mavclient import MavClient
from tests.support import SitlProcess, sitl_process

pytestmark = pytest.mark.mavlink
SPEED = 2.0  # as the other flights: faster starved the SITL's offboard timeout on a loaded CI
ROOT = Path(__file__).resolve().parents[1]
# Node's JSON.parse on every line of stdin: what a browser dashboard or Node-RED runs
NODE_CHECK = """
let bad = 0, n = 0;
require('readline').createInterface({input: process.stdin}).on('line', (line) => {
  n += 1;
  try { JSON.parse(line); } catch (e) { bad += 1; console.log('refused: ' + line.slice(0, 200)); }
}).on('close', () => { console.log(`${n} parsed, ${bad} refused`); process.exit(bad ? 1 : 0); });
"""


def short_mission(tmp: Path, start_down_m: float = -1.0, name: str = "short") -> Mission:
    """A 1 m line: every phase of a flight in a few seconds of simulated time."""
    path = tmp / f"{name}.yaml"
    path.write_text(f"name: {name}\nframe: ned\ntakeoff_altitude_m: 1.0\n"
                    f"start: [0.0, 0.0, {start_down_m}]\n"
                    f"segments:\n  - {{to: [1.0, 0.0, {start_down_m}], speed_m_s: 0.5}}\n"
                    "end_action: land\n")
    return load_mission(path)


def strict_loads(text: str) -> Any:
    """json.loads refusing NaN, Infinity and -Infinity, which are not JSON (RFC 8259)."""
    def refuse(constant: str) -> None:
        raise ValueError(f"not JSON: {constant}")
    return json.loads(text, parse_constant=refuse)


@asynccontextmanager
async def raw(port: int, topic: str) -> AsyncIterator[list[tuple[str, bytes]]]:
    """Every message on `topic` as published: (topic, payload bytes), nothing decoded."""
    seen: list[tuple[str, bytes]] = []

    async def run() -> None:
        async with aiomqtt.Client("127.0.0.1", port, identifier="test-raw") as c:
            await c.subscribe(topic, qos=1)
            async for m in c.messages:
                assert isinstance(m.payload, bytes | bytearray)
                seen.append((str(m.topic), bytes(m.payload)))

    task = asyncio.create_task(run())
    await asyncio.sleep(0.3)
    try:
        yield seen
    finally:
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)


def node_parses(payloads: list[bytes]) -> str | None:
    """Node's verdict on every payload (None when node is not installed)."""
    node = shutil.which("node")
    if node is None:
        return None
    lines = b"\n".join(p.replace(b"\n", b" ") for p in payloads) + b"\n"
    done = subprocess.run([node, "-e", NODE_CHECK], input=lines, capture_output=True,
                          timeout=60, check=False)
    assert done.returncode == 0, done.stdout.decode()
    return done.stdout.decode().strip()


def check_stamped(messages: list[tuple[str, Any]]) -> None:
    """`t` (Unix s, now-ish) and `seq` (increasing per topic kind) on every payload."""
    last: dict[str, int] = {}
    for topic, body in messages:
        kind = topic.rsplit("/", 1)[1]
        assert isinstance(body["t"], float), (topic, body)
        assert abs(body["t"] - time.time()) < 300, (topic, body)
        assert isinstance(body["seq"], int), (topic, body)
        assert body["seq"] > last.get(kind, -1), (topic, body)
        last[kind] = body["seq"]


async def test_every_payload_of_a_whole_flight_is_strict_json_with_the_vehicle_in_every_phase(
        tmp_path: Path) -> None:
    """A whole flight (arm, take-off, offboard, transfer, mission, landing) on a real broker:
    each payload parses with a strict parser (and Node's JSON.parse); telemetry in every phase
    with the local and global position, mode, armed state, battery and health."""
    mission = short_mission(tmp_path)
    with mosquitto(tmp_path) as broker, sitl_process(speed=SPEED) as sitl:
        mqtt = MqttConfig(host="127.0.0.1", port=broker.port, vehicle_id="uav61",
                          telemetry_hz=5.0)
        async with raw(broker.port, "meta-tracking/v1/uav61/#") as seen:
            result = await fly(FlightConfig(url=sitl.mavsdk_url, mission=mission, method="none",
                                            log_dir=tmp_path, time_scale=SPEED, mqtt=mqtt))
            await asyncio.sleep(0.5)
    assert result.ended_by == "mission"
    messages = [(topic, strict_loads(payload.decode())) for topic, payload in seen]
    verdict = node_parses([payload for _, payload in seen])
    print(f"{len(messages)} payloads, strict json.loads: all parsed; node: {verdict}")
    check_stamped(messages)
    status = [body["state"] for topic, body in messages if topic.endswith("/status")]
    assert status == ["online", "offline"]
    telemetry = [body for topic, body in messages if topic.endswith("/telemetry")]
    phases = list(dict.fromkeys(t["phase"] for t in telemetry))
    print("telemetry phases:", phases)
    for phase in ("takeoff", "mission", "landing"):
        assert phase in phases
    assert phases.index("takeoff") < phases.index("mission") < phases.index("landing")
    # from the 1 Hz HEARTBEAT: Takeoff's climb to 1 m may fall between two
    assert {"OFFBOARD", "LAND"} <= {t["flight_mode"] for t in telemetry}
    assert {True, False} <= {t["armed"] for t in telemetry}  # armed, and disarmed at the end
    assert telemetry[-1]["landed_state"] == "ON_GROUND"  # the state it ended in (armed still:
    assert not telemetry[-1]["in_air"]  # PX4 disarms COM_DISARM_LAND after touchdown)
    home = 47.397742, 8.545594  # params/sim.yaml's home
    placed = [t for t in telemetry if t["latitude_deg"] is not None]
    assert placed
    assert all(abs(t["latitude_deg"] - home[0]) < 1e-3 for t in placed)
    assert all(abs(t["longitude_deg"] - home[1]) < 1e-3 for t in placed)
    top = max(t["altitude_relative_m"] for t in placed)
    assert top == pytest.approx(1.0, abs=0.2)  # the take-off altitude above home
    powered = [t for t in telemetry if t["battery_v"] is not None]
    assert powered
    assert all(0 <= t["battery_remaining_pct"] <= 100 for t in powered)
    assert all(t["health_all_ok"] for t in telemetry if t["phase"] == "mission")
    flying = [t for t in telemetry if t["phase"] == "mission"]
    assert all(len(t["deviation_m"]) == 3 for t in flying)
    assert all(t["deviation_m"] is None for t in telemetry if t["phase"] == "takeoff")


async def test_an_outside_mode_change_with_the_ground_link_on_ends_and_returns(
        tmp_path: Path) -> None:
    """A ground station commands Return mid-mission: fly() ends (outside control, exit 4) and
    returns, the ending published. On Python 3.11 the TaskGroup's stale cancel request left it
    hanging here (mission_tasks.py, _uncancel_parent)."""
    with mosquitto(tmp_path) as broker, sitl_process(speed=SPEED) as sitl:
        c = gcs(sitl)

        def progress(line: str) -> None:
            if line.startswith("flying"):  # Return (4, 5), 0.3 s into the mission
                threading.Timer(0.3, lambda: c.mav.command_long_send(
                    sitl.system_id, 1, mav.MAV_CMD_DO_SET_MODE, 0, 129, 4, 5, 0, 0, 0, 0)).start()

        mqtt = MqttConfig(host="127.0.0.1", port=broker.port, vehicle_id="uav63")
        try:
            async with raw(broker.port, "meta-tracking/v1/uav63/events") as seen:
                with pytest.raises(FlightEnded) as ended:
                    await asyncio.wait_for(fly(FlightConfig(
                        url=sitl.mavsdk_url, mission=short_mission(tmp_path), method="none",
                        log_dir=tmp_path, time_scale=SPEED, mqtt=mqtt), progress=progress), 120)
                await asyncio.sleep(0.5)
        finally:
            c.close()
    assert ended.value.kind == "outside-control"
    assert str(ended.value).startswith("outside control: mode RETURN_TO_LAUNCH")
    events = [strict_loads(payload.decode()) for _, payload in seen]
    assert any(e["event"] == "ended" and e["exit_code"] == 4 for e in events)


def test_the_last_will_says_offline_with_t_and_seq(tmp_path: Path) -> None:
    """A companion killed (SIGKILL: no DISCONNECT) leaves its will: offline, with `t` (when it
    was registered, at connect) and `seq`, strict JSON."""
    script = ("import asyncio, sys\n"
              "from companion.ground.mqtt import GroundLink, MqttConfig\n"
              "async def main():\n"
              "    g = GroundLink(MqttConfig(host='127.0.0.1', port=int(sys.argv[1]), "
              "vehicle_id='uav62'))\n"
              "    t = asyncio.create_task(g.run())\n"
              "    while g.connects == 0:\n"
              "        await asyncio.sleep(0.05)\n"
              "    print('connected', flush=True)\n"
              "    await t\n"
              "asyncio.run(main())\n")

    async def watch(port: int) -> list[tuple[str, bytes]]:
        async with raw(port, "meta-tracking/v1/uav62/status") as seen:
            proc = await asyncio.create_subprocess_exec(
                sys.executable, "-c", script, str(port), stdout=asyncio.subprocess.PIPE,
                env={**os.environ, "PYTHONPATH": str(ROOT)})
            try:
                assert proc.stdout is not None
                assert await asyncio.wait_for(proc.stdout.readline(), 60) == b"connected\n"
                await asyncio.sleep(0.5)
                proc.send_signal(signal.SIGKILL)
                await proc.wait()
                deadline = time.monotonic() + 10
                while len(seen) < 2 and time.monotonic() < deadline:  # noqa: ASYNC110
                    await asyncio.sleep(0.05)
            finally:
                if proc.returncode is None:
                    proc.kill()
                    await proc.wait()
        return seen

    with mosquitto(tmp_path) as broker:
        seen = asyncio.run(watch(broker.port))
    bodies = [strict_loads(payload.decode()) for _, payload in seen]
    assert [b["state"] for b in bodies] == ["online", "offline"]
    online, will = bodies
    assert will["will"] is True
    assert isinstance(will["t"], float)
    assert will["t"] <= online["t"]  # registered at connect, before the online message
    assert isinstance(will["seq"], int)
    assert will["seq"] == online["seq"] - 1


def named(name: str) -> Callable[[Any], bool]:
    return lambda m: bool(m.param_id == name)


def gcs(sitl: SitlProcess) -> MavClient:
    c = MavClient(sitl.gcs_port)
    c.heartbeat()
    c.recv("HEARTBEAT", 10.0, lambda m: m.get_srcSystem() == sitl.system_id)
    return c


def mode_and_armed(c: MavClient, sysid: int) -> tuple[FlightMode | None, bool]:
    c.heartbeat()
    hb = c.recv("HEARTBEAT", 3.0, lambda m: m.get_srcSystem() == sysid)
    mode = next((m for m in FlightMode if m.custom_mode == hb.custom_mode), None)
    return mode, bool(hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)


def drained(c: MavClient) -> MavClient:
    """The client with what queued up while nobody read it dropped: a HEARTBEAT from before a
    flight must not answer for now."""
    while c.conn.recv_match(blocking=False) is not None:
        pass
    c.seen.clear()
    return c


def wait_disarmed(c: MavClient, sysid: int, timeout_s: float = 30.0) -> FlightMode | None:
    drained(c)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        mode, armed = mode_and_armed(c, sysid)
        if not armed:
            return mode
    raise TimeoutError("still armed")


async def test_a_path_below_the_ground_lands_in_hold_and_the_next_flight_flies(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The reported bug: start 3 m below home. The vehicle touches down in Offboard; the
    companion commands Land (accepted there), the autopilot disarms and ends in Hold, not in
    Offboard, and the next flight arms and flies. The mission check refuses this mission
    before arming (companion/missioncheck.py); it is switched off here to reach the flight's
    own defence, which holds where the check cannot see (ground higher than home)."""
    monkeypatch.setattr(fly_module, "check_mission", lambda *_a, **_k: SimpleNamespace(errors=[]))
    with sitl_process(speed=SPEED) as sitl:
        cfg = FlightConfig(url=sitl.mavsdk_url, mission=short_mission(tmp_path, 3.0, "under"),
                           method="none", log_dir=tmp_path, time_scale=SPEED)
        with pytest.raises(FlightEnded) as ended:
            await fly(cfg)
        print("ended:", ended.value)
        c = gcs(sitl)
        try:
            after = await asyncio.to_thread(wait_disarmed, c, sitl.system_id)
        finally:
            c.close()
        again = await fly(FlightConfig(url=sitl.mavsdk_url, mission=short_mission(tmp_path),
                                       method="none", log_dir=tmp_path, time_scale=SPEED))
    assert ended.value.kind == "ground-contact"
    assert ended.value.exit_code == 9
    assert str(ended.value).endswith("commanded Land")
    assert after == FlightMode.AUTO_LOITER
    assert again.ended_by == "mission"


async def test_left_in_offboard_it_still_arms_and_a_refused_arm_says_the_autopilots_reason(
        tmp_path: Path) -> None:
    """Disarmed in Offboard (as an earlier flight may leave PX4): the companion switches to
    Hold and flies. With the battery critically low the arm is refused, and the error carries
    the autopilot's STATUSTEXT, not only COMMAND_DENIED."""
    with sitl_process(speed=SPEED) as sitl:
        sysid = sitl.system_id
        c = gcs(sitl)  # one client: the GCS link answers its first sender only, as PX4's
        try:
            for _ in range(10):  # a fresh setpoint stream, then Offboard while disarmed
                c.mav.set_position_target_local_ned_send(0, sysid, 1, mav.MAV_FRAME_LOCAL_NED,
                                                         2552, 0, 0, -1, 0, 0, 0, 0, 0, 0, 0, 0)
                await asyncio.sleep(0.02)
            assert c.command(sysid, mav.MAV_CMD_DO_SET_MODE, 129, 6, 0).result == 0
            assert mode_and_armed(c, sysid) == (FlightMode.OFFBOARD, False)
            flown = await fly(FlightConfig(url=sitl.mavsdk_url, mission=short_mission(tmp_path),
                                           method="none", log_dir=tmp_path, time_scale=SPEED))
            await asyncio.to_thread(wait_disarmed, c, sysid)
            for name, value in (("SIM_BAT_MIN_PCT", 2.0), ("SIM_BAT_DRAIN", 2.0)):
                c.mav.param_set_send(sysid, 1, name.encode(), value, mav.MAV_PARAM_TYPE_REAL32)
                echo = c.recv("PARAM_VALUE", 5.0, named(name))
                assert echo.param_value == value
            assert c.command(sysid, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0  # drains
            c.wait_for(lambda: (m := c.last("SYS_STATUS")) is not None
                       and m.battery_remaining < 5, 20.0)
            assert c.command(sysid, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0).result == 0
        finally:
            c.close()
        with pytest.raises(FlightError) as refused:
            await fly(FlightConfig(url=sitl.mavsdk_url, mission=short_mission(tmp_path),
                                   method="none", log_dir=tmp_path, time_scale=SPEED))
    print("refused:", refused.value)
    assert flown.ended_by == "mission"
    assert refused.value.exit_code == 2
    assert str(refused.value) == ("refusing to take off: arm refused: COMMAND_DENIED "
                                  "(autopilot: Arming denied: battery critically low)")
