"""Ground commands worth obeying (issue 13, item 3), against a real mosquitto on loopback.

The GroundLink alone where a flight adds nothing (retained, hostile, replayed, stale, signed
commands), the companion's own CLIs as subprocesses (`companion command`, `companion fly`
against `sitl run`) where they are what a user runs, and the compose scenario's password
file and ACL (docker/mosquitto/) in the broker the scenario ships."""

from __future__ import annotations

import asyncio
import json
import os
import shutil
import subprocess
import sys
import time
from collections.abc import AsyncIterator, Callable
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Any

import aiomqtt
import pytest

from companion.flight.fly import FlightConfig, fly
from companion.ground.commands import CommandCheck, CommandPolicy, Refused, encode, signature
from companion.ground.mqtt import GroundLink, MqttConfig
from companion.mission import load_mission
from tests.broker import Broker, free_port, listening, mosquitto, mosquitto_exe
from tests.mavclient import MavClient
from tests.support import sitl_process

ROOT = Path(__file__).resolve().parents[1]
KEY = b"0123456789abcdef0123456789abcdef"
SPEED = 3.0
needs_mosquitto = pytest.mark.skipif(mosquitto_exe() is None, reason="needs Debian's mosquitto")


def cmd_topic(vehicle: str) -> str:
    return f"meta-tracking/v1/{vehicle}/cmd"


def command(name: str, vehicle: str, *, seq: int | None = None, age_s: float = 0.0,
            key: bytes | None = None) -> bytes:
    return encode(name, vehicle, time.time() - age_s, time.time_ns() // 1000 if seq is None
                  else seq, key)


async def publish(port: int, topic: str, payload: bytes, *, retain: bool = False,
                  username: str | None = None, password: str | None = None) -> None:
    async with aiomqtt.Client("127.0.0.1", port, identifier=f"test-pub-{time.time_ns()}",
                              username=username, password=password) as c:
        await c.publish(topic, payload, qos=1, retain=retain)


def raw_publish(port: int, topic: str, payload: bytes) -> None:
    """One QoS 0 PUBLISH over a bare MQTT 3.1.1 connection: paho takes 15 s to write 200 MB,
    a socket's sendall a fraction of a second, so the payload reaches the broker mid-flight."""
    def varint(n: int) -> bytes:
        out = bytearray()
        while True:
            n, byte = divmod(n, 128)
            out.append(byte | (128 if n else 0))
            if not n:
                return bytes(out)

    def string(b: bytes) -> bytes:
        return len(b).to_bytes(2, "big") + b

    import socket  # noqa: PLC0415

    connect = string(b"MQTT") + bytes([4, 0x02, 0, 60]) + string(b"test-raw-%d" % time.time_ns())
    name = string(topic.encode())
    with socket.create_connection(("127.0.0.1", port), timeout=30) as s:
        s.sendall(b"\x10" + varint(len(connect)) + connect)
        assert s.recv(4)[:1] == b"\x20"  # CONNACK
        s.sendall(b"\x30" + varint(len(name) + len(payload)) + name)
        s.sendall(payload)
        s.sendall(b"\xe0\x00")  # DISCONNECT


async def until(cond: Callable[[], bool], what: str, timeout_s: float = 10.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not cond():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        await asyncio.sleep(0.02)


@asynccontextmanager
async def ground_link(cfg: MqttConfig) -> AsyncIterator[GroundLink]:
    ground = GroundLink(cfg)
    task = asyncio.create_task(ground.run())
    await until(lambda: ground.connects > 0, "the ground link to connect")
    await asyncio.sleep(0.3)  # its subscription to cmd follows the connection
    try:
        yield ground
    finally:
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)


def answers(seen: list[tuple[float, str, Any]]) -> list[dict[str, Any]]:
    return [b for _, t, b in seen if t.endswith("/events")
            and b.get("event") in ("command_accepted", "command_refused")]


async def wait_answers(seen: list[tuple[float, str, Any]], n: int) -> list[dict[str, Any]]:
    await until(lambda: len(answers(seen)) >= n, f"{n} command answers")
    return answers(seen)


# ------------------------------------------------------------------ the check, without a broker
def test_the_check_refuses_stale_future_replayed_and_foreign_commands() -> None:
    check = CommandCheck("uav", CommandPolicy(max_age_s=5.0, clock_skew_s=1.0))
    now = 1_000_000.0
    assert check.check(encode("land", "uav", now - 5.5, 10), now) == ("land", 10)  # skew allowed
    with pytest.raises(Refused, match=r"replayed: seq 10 is not greater than the last accepted 10"):
        check.check(encode("land", "uav", now, 10), now)
    with pytest.raises(Refused, match="replayed: seq 9"):
        check.check(encode("hold", "uav", now, 9), now)
    with pytest.raises(Refused, match=r"stale: sent 6.5 s ago \(bound 5 s \+ 1 s of clock skew\)"):
        check.check(encode("land", "uav", now - 6.5, 11), now)
    with pytest.raises(Refused, match=r"from the future: t is 2.0 s ahead"):
        check.check(encode("land", "uav", now + 2.0, 12), now)
    with pytest.raises(Refused, match="for vehicle 'other', this is 'uav'"):
        check.check(encode("land", "other", now, 13), now)
    for bad, why in [(b'"land"', "not a JSON object"), (b'{"command": "land"}', "no vehicle"),
                     (json.dumps({"command": "land", "vehicle": "uav", "t": now}).encode(),
                      "no sequence number"),
                     (json.dumps({"command": "fly-away", "vehicle": "uav", "t": now, "seq": 20}
                                 ).encode(), "unknown command 'fly-away'")]:
        with pytest.raises(Refused, match=why):
            check.check(bad, now)
    assert check.check(encode("abort", "uav", now, 14), now) == ("abort", 14)  # refusals cost nothing


def test_the_signed_form_is_checked_over_the_exact_text() -> None:
    check = CommandCheck("uav", CommandPolicy(), key=KEY)
    now = time.time()
    with pytest.raises(Refused, match="unsigned: this companion obeys only commands signed"):
        check.check(encode("land", "uav", now, 1), now)
    with pytest.raises(Refused, match="wrong signature"):
        check.check(encode("land", "uav", now, 1, key=b"another key, 16 bytes or more"), now)
    doc = json.loads(encode("land", "uav", now, 1, key=KEY))
    doc["signed"] = doc["signed"].replace('"land"', '"abort"')  # tampered after signing
    with pytest.raises(Refused, match="wrong signature"):
        check.check(json.dumps(doc).encode(), now)
    assert check.check(encode("land", "uav", now, 1, key=KEY), now) == ("land", 1)
    text = json.dumps({"command": "hold", "vehicle": "uav", "t": now, "seq": 2})
    by_hand = json.dumps({"signed": text, "hmac": signature(KEY, text).upper()}).encode()
    assert check.check(by_hand, now) == ("hold", 2)  # any client: HMAC-SHA256 of the text
    unkeyed = CommandCheck("uav", CommandPolicy())
    with pytest.raises(Refused, match="signed, but this companion has no key"):
        unkeyed.check(encode("land", "uav", now, 3, key=KEY), now)


# ------------------------------------------------------------------------- against the broker
async def test_a_retained_abort_is_ignored_by_a_later_listener(tmp_path: Path) -> None:
    with mosquitto(tmp_path) as broker:
        # left on the broker by an earlier session, fresh and well-formed: only retained
        await publish(broker.port, cmd_topic("uav51"), command("abort", "uav51"), retain=True)
        cfg = MqttConfig("127.0.0.1", broker.port, vehicle_id="uav51", commands=True)
        async with listening(broker.port, "meta-tracking/v1/uav51/events") as seen, \
                ground_link(cfg) as ground:
            first = await wait_answers(seen, 1)
            assert first[0]["event"] == "command_refused"
            assert first[0]["reason"].startswith("a retained message")
            assert ground.take_command() is None
            await publish(broker.port, cmd_topic("uav51"), command("land", "uav51"))
            assert await asyncio.wait_for(ground.next_command(), 10) == "land"
            assert (await wait_answers(seen, 2))[1]["event"] == "command_accepted"


async def test_nested_and_oversized_payloads_are_refused_and_a_later_land_obeyed(
        tmp_path: Path) -> None:
    with mosquitto(tmp_path) as broker:
        cfg = MqttConfig("127.0.0.1", broker.port, vehicle_id="uav52", commands=True)
        async with listening(broker.port, "meta-tracking/v1/uav52/events") as seen, \
                ground_link(cfg) as ground:
            topic = cmd_topic("uav52")
            await publish(broker.port, topic, b"[" * 2000 + b"]" * 2000)  # 4 kB: json recursed
            await publish(broker.port, topic, b"{" * 5000)  # over 4096 bytes: refused unread
            # 8 MB: over the packet size the companion states in its MQTT 5 CONNECT (payload
            # bound + 1 kB): the broker drops it, the companion never receives it
            await publish(broker.port, topic, b'{"command": "land", "pad": "' + b"x" * 8_000_000
                          + b'"}')
            await publish(broker.port, topic, bytes([0xFF, 0xFE]) * 10)
            await publish(broker.port, topic, command("land", "uav52"))
            got = await wait_answers(seen, 4)
            reasons = [a.get("reason", "") for a in got[:3]]
            assert "nested 2000 levels deep, over the bound of 4" in reasons[0]
            assert "5000 bytes, over the 4096-byte bound" in reasons[1]
            assert "not UTF-8" in reasons[2]
            assert got[3]["event"] == "command_accepted"
            assert ground.take_command() == "land"
            assert ground.listener_restarts == 0
            assert ground.mqtt5
            await asyncio.sleep(0.3)
            assert len(answers(seen)) == 4  # nothing about the 8 MB one: it never came


async def test_replayed_and_stale_commands_are_refused_over_the_broker(tmp_path: Path) -> None:
    with mosquitto(tmp_path) as broker:
        cfg = MqttConfig("127.0.0.1", broker.port, vehicle_id="uav53", commands=True)
        async with listening(broker.port, "meta-tracking/v1/uav53/events") as seen, \
                ground_link(cfg) as ground:
            topic = cmd_topic("uav53")
            hold = command("hold", "uav53", seq=100)
            await publish(broker.port, topic, hold)
            await publish(broker.port, topic, hold)  # the same message again: a replay
            await publish(broker.port, topic, command("land", "uav53", age_s=30.0, seq=200))
            got = await wait_answers(seen, 3)
            assert got[0] == got[0] | {"event": "command_accepted", "command": "hold", "seq": 100}
            assert got[1]["reason"].startswith("replayed: seq 100")
            assert got[2]["reason"].startswith("stale: sent 30.")
            assert ground.take_command() == "hold"
            assert ground.take_command() is None


async def test_without_commands_the_cmd_topic_is_not_even_subscribed(tmp_path: Path) -> None:
    with mosquitto(tmp_path) as broker:
        cfg = MqttConfig("127.0.0.1", broker.port, vehicle_id="uav54", commands=False)
        async with listening(broker.port, "meta-tracking/v1/uav54/events") as seen, \
                ground_link(cfg) as ground:
            await publish(broker.port, cmd_topic("uav54"), b"[" * 100_000)
            await publish(broker.port, cmd_topic("uav54"), command("land", "uav54"))
            ground.event("probe")  # published after both: once it arrives, so would answers
            await until(lambda: any(b.get("event") == "probe" for _, _, b in seen), "the probe")
            assert answers(seen) == []
            assert ground.take_command() is None


async def test_hmac_commands_by_the_cli_accepted_and_refused(tmp_path: Path) -> None:
    key_file, wrong = tmp_path / "key", tmp_path / "wrong"
    key_file.write_bytes(KEY + b"\n")
    wrong.write_bytes(b"not the vehicle's key at all\n")
    with mosquitto(tmp_path) as broker:
        cfg = MqttConfig("127.0.0.1", broker.port, vehicle_id="uav55", commands=True, key=KEY)
        async with ground_link(cfg) as ground:
            def send(*extra: str) -> asyncio.Future[subprocess.CompletedProcess[str]]:
                return asyncio.get_running_loop().run_in_executor(None, lambda: subprocess.run(
                    [sys.executable, "-m", "companion", "command", "land", "--mqtt",
                     f"127.0.0.1:{broker.port}", "--vehicle", "uav55", *extra],
                    capture_output=True, text=True, timeout=60, check=False))

            unsigned = await send()
            assert unsigned.returncode == 1
            assert "refused: unsigned" in unsigned.stdout
            wrong_key = await send("--mqtt-key-file", str(wrong))
            assert wrong_key.returncode == 1
            assert "refused: wrong signature" in wrong_key.stdout
            assert ground.take_command() is None
            signed = await send("--mqtt-key-file", str(key_file))
            assert signed.returncode == 0, signed.stderr
            assert "accepted: land" in signed.stdout
            assert ground.take_command() == "land"
            env = await asyncio.get_running_loop().run_in_executor(None, lambda: subprocess.run(
                [sys.executable, "-m", "companion", "command", "hold", "--mqtt",
                 f"127.0.0.1:{broker.port}", "--vehicle", "uav55", "--mqtt-key-env", "GROUND_KEY"],
                capture_output=True, text=True, timeout=60, check=False,
                env=os.environ | {"GROUND_KEY": KEY.decode()}))
            assert env.returncode == 0, env.stderr
            assert ground.take_command() == "hold"


async def test_a_failing_listener_is_logged_and_started_again(tmp_path: Path,
                                                              caplog: pytest.LogCaptureFixture
                                                              ) -> None:
    class Fragile(GroundLink):
        """The per-message check is in a try; a failure outside it (none is known) is forced
        here, once, to show the listener's own restart."""

        failed = False

        def _on_command(self, message: aiomqtt.Message) -> None:
            if not self.failed:
                self.failed = True
                raise RecursionError("forced")
            super()._on_command(message)

    with mosquitto(tmp_path) as broker:
        cfg = MqttConfig("127.0.0.1", broker.port, vehicle_id="uav56", commands=True)
        ground = Fragile(cfg)
        task = asyncio.create_task(ground.run())
        try:
            await until(lambda: ground.connects > 0, "the connection")
            await asyncio.sleep(0.3)
            await publish(broker.port, cmd_topic("uav56"), command("abort", "uav56"))
            await until(lambda: ground.listener_restarts == 1, "the restart")
            await publish(broker.port, cmd_topic("uav56"), command("land", "uav56"))
            assert await asyncio.wait_for(ground.next_command(), 10) == "land"
            assert ground.connects == 1  # the same connection: only the listener restarted
        finally:
            task.cancel()
            await asyncio.gather(task, return_exceptions=True)
    assert "ground command listener failed; starting it again" in caplog.text


# ------------------------------------------------------- the compose broker's passwords and ACL
@needs_mosquitto
async def test_the_compose_broker_config_keeps_each_vehicle_to_its_own_topics(
        tmp_path: Path) -> None:
    """docker/mosquitto/ as shipped (entrypoint, mosquitto.conf, acl), moved to loopback."""
    port = free_port()
    conf = (ROOT / "docker" / "mosquitto" / "mosquitto.conf").read_text()
    conf = conf.replace("listener 1883 0.0.0.0", f"listener {port} 127.0.0.1")
    conf = conf.replace("/mosquitto/passwd", str(tmp_path / "passwd"))
    conf = conf.replace("/etc/mosquitto/meta-tracking/acl", str(ROOT / "docker" / "mosquitto" /
                                                                "acl"))
    if os.geteuid() == 0:  # mosquitto started as root drops to its own user, as the image's
        conf += "user root\n"  # USER does: here the files are root's, in the test's directory
    (tmp_path / "mosquitto.conf").write_text(conf)
    env = os.environ | {"MOSQUITTO_CONF": str(tmp_path / "mosquitto.conf"),
                        "MOSQUITTO_PASSWD": str(tmp_path / "passwd"),
                        "MQTT_USERS": "uav57=pw-uav57 uav58=pw-uav58 ground=pw-ground",
                        "PATH": f"{Path(str(mosquitto_exe())).parent}:{os.environ['PATH']}"}
    assert shutil.which("mosquitto_passwd") is not None
    broker = Broker(port, tmp_path / "mosquitto.conf")
    log = (tmp_path / "broker.log").open("w")
    broker.proc = subprocess.Popen(  # noqa: ASYNC220 - starts a server, never waits on it
        [str(ROOT / "docker" / "mosquitto" / "entrypoint.sh")], env=env,
        stdout=log, stderr=subprocess.STDOUT)
    await until(lambda: _listens(port), "the broker", 15)
    try:
        with pytest.raises(aiomqtt.MqttError, match=r"[Nn]ot authori[sz]ed|[Bb]ad user"):
            await publish(port, cmd_topic("uav57"), command("land", "uav57"))  # anonymous
        with pytest.raises(aiomqtt.MqttError, match=r"[Nn]ot authori[sz]ed|[Bb]ad user"):
            await publish(port, cmd_topic("uav57"), command("land", "uav57"), username="uav57",
                          password="wrong")
        cfg = MqttConfig("127.0.0.1", port, vehicle_id="uav57", username="uav57",
                         password="pw-uav57", commands=True)
        async with _listening_as(port, "meta-tracking/v1/#", "ground", "pw-ground") as seen, \
                ground_link(cfg) as ground:
            # another vehicle cannot command uav57 (the broker drops it), the ground can
            await publish(port, cmd_topic("uav57"), command("abort", "uav57"), username="uav58",
                          password="pw-uav58")
            await publish(port, cmd_topic("uav57"), command("land", "uav57"), username="ground",
                          password="pw-ground")
            assert await asyncio.wait_for(ground.next_command(), 10) == "land"
            got = await wait_answers(seen, 1)
            assert [a["event"] for a in got] == ["command_accepted"]
            assert ground.take_command() is None  # the abort never arrived
            # uav58 cannot pose as uav57 on its topics either
            await publish(port, "meta-tracking/v1/uav57/status", b'{"state": "spoofed"}',
                          username="uav58", password="pw-uav58")
            ground.event("probe")
            await until(lambda: any(b.get("event") == "probe" for _, _, b in seen), "the probe")
            states = [b.get("state") for _, t, b in seen if t.endswith("/status")]
            assert "spoofed" not in states
            assert "online" in states  # uav57's own status, written under its name
    finally:
        broker.kill()
        log.close()


def _listens(port: int) -> bool:
    import socket  # noqa: PLC0415

    with socket.socket() as s:
        return s.connect_ex(("127.0.0.1", port)) == 0


@asynccontextmanager
async def _listening_as(port: int, topic: str, username: str,
                        password: str) -> AsyncIterator[list[tuple[float, str, Any]]]:
    seen: list[tuple[float, str, Any]] = []

    async def run() -> None:
        async with aiomqtt.Client("127.0.0.1", port, identifier="test-ground-station",
                                  username=username, password=password) as c:
            await c.subscribe(topic, qos=1)
            async for m in c.messages:
                raw = m.payload
                if isinstance(raw, bytes | bytearray) and not str(m.topic).endswith("/cmd"):
                    seen.append((time.monotonic(), str(m.topic), json.loads(raw)))

    task = asyncio.create_task(run())
    await asyncio.sleep(0.3)
    try:
        yield seen
    finally:
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)


# ------------------------------------------------------------------------------ real flights
_GCS: dict[int, MavClient] = {}


def gcs_client(gcs_port: int) -> MavClient:
    """One ground station per SITL GCS port, kept: the link latches its first sender and
    answers only it (as PX4), so a second client would hear nothing."""
    if gcs_port not in _GCS:
        _GCS[gcs_port] = MavClient(gcs_port)
    return _GCS[gcs_port]


def landed_and_disarmed(gcs_port: int) -> bool:
    """What Land ends in, as the SITL's GCS link reports it: on the ground and disarmed (the
    SITL, as PX4, disarms COM_DISARM_LAND after touching down, then leaves Land for Hold)."""
    from pymavlink.dialects.v20 import common as mav  # noqa: PLC0415

    gcs = gcs_client(gcs_port)
    try:
        gcs.heartbeat()
        gcs.recv("HEARTBEAT", 15.0, every=gcs.heartbeat,
                 cond=lambda m: not m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
        ext = gcs.recv("EXTENDED_SYS_STATE", 5.0, every=gcs.heartbeat)
    except TimeoutError:  # still armed
        return False
    return bool(ext.landed_state == mav.MAV_LANDED_STATE_ON_GROUND)


@pytest.mark.mavlink
def test_a_flight_obeys_a_valid_land_after_hostile_payloads(tmp_path: Path) -> None:
    """`companion fly --mqtt-commands` against `sitl run`: nested, oversized, stale and foreign
    payloads mid-mission change nothing; the valid land after them ends the flight in Land
    (exit code 0), and a replay of that land is refused. The 200 MB payload of the issue is
    dropped by the broker (the companion's MQTT 5 maximum packet size): received, it held the
    companion's loop for 3.1 s (measured), past the watchdog."""
    # real time (the mission's 10 s): the sequence below must arrive within it on a busy machine
    with mosquitto(tmp_path) as broker, sitl_process(speed=1.0, instance=50) as sitl:
        proc = subprocess.Popen(
            [sys.executable, "-m", "companion", "fly", str(ROOT / "missions" / "paper-slalom.yaml"),
             "--url", sitl.mavsdk_url, "--method", "none", "--speed", "1",
             "--log", str(tmp_path / "logs"), "--vehicle", "uav50", "--mqtt",
             f"127.0.0.1:{broker.port}", "--mqtt-commands"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        assert proc.stdout is not None
        for line in proc.stdout:
            if "flying paper-slalom" in line:
                break

        async def hostile() -> list[dict[str, Any]]:
            topic = cmd_topic("uav50")
            async with listening(broker.port, "meta-tracking/v1/uav50/events") as seen, \
                    aiomqtt.Client("127.0.0.1", broker.port, identifier="test-hostile") as c:
                await c.publish(topic, b"[" * 2000 + b"]" * 2000, qos=1)
                await asyncio.get_running_loop().run_in_executor(
                    None, raw_publish, broker.port, topic, b"[" * 200_000_000)  # the issue's
                await c.publish(topic, b"[" * 5000, qos=1)  # refused by the companion
                await c.publish(topic, command("abort", "uav50", age_s=60), qos=1)
                await c.publish(topic, command("abort", "uav49"), qos=1)
                await asyncio.sleep(0.5)  # the mission flies on meanwhile
                land = command("land", "uav50")
                await c.publish(topic, land, qos=1)
                await c.publish(topic, land, qos=1)
                await until(lambda: len(answers(seen)) >= 6, "six answers", 30)
                return answers(seen)

        got = asyncio.run(hostile())
        out, err = proc.communicate(timeout=120)
        on_ground = landed_and_disarmed(sitl.gcs_port)
    assert proc.returncode == 0, err
    assert [a["event"] for a in got] == ["command_refused"] * 4 + ["command_accepted",
                                                                    "command_refused"]
    assert "nested 2000 levels deep" in got[0]["reason"]
    assert "5000 bytes, over the 4096-byte bound" in got[1]["reason"]
    assert got[2]["reason"].startswith("stale")
    assert "for vehicle 'uav49'" in got[3]["reason"]
    assert got[5]["reason"].startswith("replayed")
    assert "mission done (ground: land); end action land" in out
    assert "land complete" in out
    assert on_ground


def climbing(gcs_port: int, above_m: float) -> None:
    """Until the SITL's GCS link reports the vehicle above `above_m` (blocking)."""
    gcs = gcs_client(gcs_port)
    gcs.recv("LOCAL_POSITION_NED", 60.0, cond=lambda m: -m.z > above_m, every=gcs.heartbeat)


@pytest.mark.mavlink
async def test_a_land_during_take_off_is_obeyed_there(tmp_path: Path) -> None:
    """Commands act in every phase: a land accepted while the vehicle climbs lands it at once,
    not at the mission's start."""
    mission = load_mission(ROOT / "missions" / "paper-slalom.yaml")
    loop = asyncio.get_running_loop()
    with mosquitto(tmp_path) as broker, sitl_process(speed=SPEED, instance=51) as sitl:
        mqtt = MqttConfig("127.0.0.1", broker.port, vehicle_id="uav51", commands=True)

        async def land_when_climbing() -> None:
            await loop.run_in_executor(None, climbing, sitl.gcs_port, 0.3)
            await publish(broker.port, cmd_topic("uav51"), command("land", "uav51"))

        async with listening(broker.port, "meta-tracking/v1/uav51/events") as seen:
            cfg = FlightConfig(url=sitl.mavsdk_url, mission=mission, method="none",
                               log_dir=tmp_path, time_scale=SPEED, mqtt=mqtt)
            sender = asyncio.create_task(land_when_climbing())
            result = await fly(cfg)
            await sender
        on_ground = await loop.run_in_executor(None, landed_and_disarmed, sitl.gcs_port)
    assert mission.takeoff_altitude_m > 0.6  # so that 0.3 m is mid-climb
    assert result.ended_by == "ground: land"
    assert result.steps == 0  # no mission flown
    stages = [b.get("stage") for _, _, b in seen if b.get("event") == "stage"]
    assert "mission" not in stages
    assert "offboard" not in stages  # not even the transfer: it landed from the climb
    texts = [b.get("text") for _, _, b in seen]
    assert "ground command land before the mission; end action land" in texts
    assert "land complete" in texts
    assert on_ground
