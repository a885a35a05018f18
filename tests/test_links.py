"""The SITL's links as PX4 runs them: a latched partner, MAVLink 2 signing, no replay after a
pause, an emulated link latency. Live tests use SITL instances 60-66."""

from __future__ import annotations

import asyncio
import itertools
import math
import random
import signal
import socket
import statistics
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from pymavlink.dialects.v20 import common as mav

from sitl.mavlink import link as sitl_link
from sitl.mavlink.codec import ParseStats, parse_datagram
from sitl.mavlink.link import Link
from sitl.mavlink.linkdelay import LinkDelay
from sitl.mavlink.server import ServerOptions, SitlServer
from sitl.mavlink.signing import (
    NEW_STREAM_WINDOW,
    KeyFileError,
    SignatureCheck,
    SigningKey,
    now_ticks,
    read_key_file,
)
from tests.mavclient import MavClient
from tests.support import sitl_process

POS_ONLY = 2552
KEY = bytes(random.Random(13).randrange(256) for _ in range(32))
HOLD_MODE = (4 << 16) | (3 << 24)  # PX4 custom mode AUTO_LOITER


def _encoder(key: bytes | None = None, link_id: int = 0, timestamp: int | None = None,
             sysid: int = 255) -> mav.MAVLink:
    enc = mav.MAVLink(None, srcSystem=sysid, srcComponent=190)
    if key is not None:
        enc.signing.secret_key = key
        enc.signing.sign_outgoing = True
        enc.signing.link_id = link_id
        enc.signing.timestamp = now_ticks() if timestamp is None else timestamp
    return enc


def _one(packet: bytes) -> Any:
    (msg,) = parse_datagram(packet, ParseStats())
    return msg


# ---------------------------------------------------------------------- offline: the parts
def test_key_files_in_each_documented_format_and_bad_ones_named(tmp_path: Path) -> None:
    raw, px4, hexed = tmp_path / "raw.key", tmp_path / "px4.bin", tmp_path / "hex.txt"
    raw.write_bytes(KEY)
    px4.write_bytes(KEY + struct.pack("<Q", 123456))
    hexed.write_text(KEY.hex() + "\n")
    assert read_key_file(raw) == (KEY, 0)
    assert read_key_file(px4) == (KEY, 123456)
    assert read_key_file(hexed) == (KEY, 0)
    assert read_key_file(tmp_path / "absent") is None
    bad = tmp_path / "short.key"
    bad.write_bytes(b"x" * 31)
    with pytest.raises(KeyFileError, match=r"short\.key: 31 bytes; expected 32"):
        read_key_file(bad)
    assert not SigningKey(None).active
    blank = tmp_path / "blank.bin"
    blank.write_bytes(bytes(40))  # PX4: an all-zero key and timestamp means signing off
    assert not SigningKey(blank).active


def test_the_signature_check_refuses_unsigned_forged_replayed_and_old_packets() -> None:
    key = SigningKey()
    key._set(KEY, now_ticks())
    check = SignatureCheck(key)
    command = mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0,
                                               0, 0, 0, 0, 0)
    good = command.pack(_encoder(KEY))
    assert check.refusal(_one(good)) is None
    assert check.refusal(_one(good)) == "replayed (timestamp not newer)"
    assert check.refusal(_one(command.pack(_encoder()))) == "unsigned"
    heartbeat = mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)
    assert check.refusal(_one(heartbeat.pack(_encoder()))) is None  # PX4's allow-list
    assert check.refusal(_one(command.pack(_encoder(bytes(32 * [7]))))) == "bad signature"
    old = key.timestamp - NEW_STREAM_WINDOW - 1000
    stale = command.pack(_encoder(KEY, link_id=9, timestamp=old))
    assert check.refusal(_one(stale)) == "too old (new stream over a minute behind)"
    # a forged packet with a far-future timestamp must not lock the real stream out
    forged = bytearray(command.pack(_encoder(bytes(32), link_id=0, timestamp=2**47)))
    assert check.refusal(_one(bytes(forged))) == "bad signature"
    assert check.refusal(_one(command.pack(_encoder(KEY)))) is None
    assert check.refused == {"replayed (timestamp not newer)": 1, "unsigned": 1,
                             "bad signature": 2, "too old (new stream over a minute behind)": 1}


def test_the_link_delay_keeps_its_order_its_range_and_its_mean() -> None:
    d = LinkDelay(0.2, 0.05, seed=3)
    sends = [i * 0.003 for i in range(20_000)]  # 60 s of telemetry at 333 packets/s
    dues = [d.due(t) for t in sends]
    delays = [due - t for due, t in zip(dues, sends, strict=True)]
    assert all(b >= a for a, b in itertools.pairwise(dues))  # first in, first out
    assert min(delays) >= 0.15 - 1e-9
    assert max(delays) <= 0.25 + 1e-9
    assert statistics.mean(delays) == pytest.approx(0.2, abs=0.005)
    assert statistics.pstdev(delays) > 0.015  # it does wander
    again = LinkDelay(0.2, 0.05, seed=3)
    assert [again.due(t) for t in sends[:100]] == dues[:100]  # seeded
    with pytest.raises(ValueError, match="jitter must lie in"):
        LinkDelay(0.01, 0.02)


# ---------------------------------------------------------------------- live: the partner
@pytest.mark.mavlink
async def test_a_stray_heartbeat_and_a_flood_do_not_divert_the_companions_telemetry() -> None:
    """PX4 keeps one partner: a stray sender before MAVSDK connects, and a flood from another
    socket mid-flight, get nothing, and MAVSDK keeps its position stream at the normal rate."""
    with sitl_process(instance=60) as sitl:
        stray = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        flooder = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        stray.setblocking(False)
        flooder.setblocking(False)
        target = ("127.0.0.1", sitl.offboard_port)
        enc = _encoder(sysid=200)
        heartbeat = mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID,
                                                  0, 0, 0, 3)
        try:
            stray.sendto(heartbeat.pack(enc), target)  # before the companion is there
            await asyncio.sleep(1.5)
            cfg = Configuration.create_with_component_type(ComponentType.COMPANION_COMPUTER)
            async with Mavsdk(cfg) as m:
                await m.add_any_connection(sitl.mavsdk_url)
                system = await m.first_autopilot(timeout_s=15.0)
                assert system is not None, "MAVSDK saw no autopilot: the stray took the link"
                tel = TelemetryAsync(system)
                stamps: list[float] = []

                async def positions() -> None:
                    async for _ in tel.subscribe_position_velocity_ned():
                        stamps.append(time.monotonic())

                task = asyncio.create_task(positions())
                await asyncio.sleep(3.0)
                t0 = time.monotonic()
                await asyncio.sleep(3.0)
                t1 = time.monotonic()
                clean = sum(t0 <= s < t1 for s in stamps) / (t1 - t0)
                stop = threading.Event()
                sent = [0]

                def flood() -> None:
                    rng = random.Random(5)
                    frames = [heartbeat.pack(enc) for _ in range(50)]
                    while not stop.is_set() and sent[0] < 60_000:
                        for frame in frames:
                            flooder.sendto(frame if rng.random() < 0.8 else rng.randbytes(40),
                                           target)
                        sent[0] += len(frames)
                        time.sleep(0.002)

                thread = threading.Thread(target=flood, daemon=True)
                thread.start()
                t2 = time.monotonic()
                await asyncio.sleep(4.0)
                t3 = time.monotonic()
                stop.set()
                thread.join()
                flooded = sum(t2 <= s < t3 for s in stamps) / (t3 - t2)
                task.cancel()
                await asyncio.gather(task, return_exceptions=True)
            received = 0
            for s in (stray, flooder):
                while True:
                    try:
                        s.recvfrom(65535)
                    except BlockingIOError:
                        break
                    received += 1
        finally:
            stray.close()
            flooder.close()
    print(f"position rate at MAVSDK: {clean:.1f} Hz clean, {flooded:.1f} Hz during a flood of "
          f"{sent[0]} packets; the other senders received {received} datagrams")
    assert clean > 25.0  # LOCAL_POSITION_NED at 30 Hz on the offboard link
    assert flooded > 0.8 * clean
    assert sent[0] > 10_000
    assert received == 0


@pytest.mark.mavlink
def test_the_gcs_link_latches_its_first_sender_and_keeps_it() -> None:
    """PX4's stock link (no -t): the first ground station to write is the partner until exit;
    a second one is handled (its command runs) but answered nowhere but at the partner."""
    with sitl_process(instance=66) as sitl:
        first, second = MavClient(sitl.gcs_port), MavClient(sitl.gcs_port, sysid=250)
        sysid = sitl.system_id
        try:
            first.heartbeat()
            first.recv("HEARTBEAT", 10.0, lambda m: m.get_srcSystem() == sysid)
            for _ in range(20):
                second.heartbeat()
            second.mav.command_long_send(sysid, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0,
                                         0, 0, 0, 0)
            ack = first.recv("COMMAND_ACK", 3.0)  # the answer to the second goes to the partner
            assert (ack.target_system, ack.result) == (250, mav.MAV_RESULT_ACCEPTED)
            first.recv("LOCAL_POSITION_NED", 2.0)  # still streaming to the partner
            assert second.conn.recv_match(blocking=True, timeout=2.0) is None
        finally:
            first.close()
            second.close()
    assert "21 messages from other senders" in "\n".join(sitl.output)


# ---------------------------------------------------------------------- live: signing
def _command(enc: mav.MAVLink, sysid: int, command: int, *params: float) -> bytes:
    p = [*params, *([0.0] * (7 - len(params)))]
    return bytes(mav.MAVLink_command_long_message(sysid, 1, command, 0, *p).pack(enc))


def _acks(c: MavClient, command: int, within_s: float) -> int:
    """COMMAND_ACKs for `command` arriving within within_s."""
    n = 0
    end = time.monotonic() + within_s
    while time.monotonic() < end:
        msg = c.conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.05)
        if msg is not None and msg.command == command:
            n += 1
    return n


@pytest.mark.mavlink
def test_signed_commands_are_obeyed_and_unsigned_forged_or_replayed_ones_refused(
        tmp_path: Path) -> None:
    keyfile = tmp_path / "signing.key"
    keyfile.write_bytes(KEY)
    with sitl_process("--signing-key", str(keyfile), instance=61) as sitl:
        c = MavClient.offboard(sitl)
        sysid = sitl.system_id
        # the client's own parser now refuses anything the SITL does not sign with KEY
        c.conn.setup_signing(KEY, sign_outgoing=True, link_id=1)
        port = ("127.0.0.1", sitl.offboard_port)
        version = float(mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        try:
            hb = c.recv("HEARTBEAT", 10.0, lambda m: m.get_srcSystem() == sysid)
            assert hb.get_signed()
            # signed: acted on and answered
            assert c.command(sysid, mav.MAV_CMD_REQUEST_MESSAGE, version).result == 0
            assert c.recv("AUTOPILOT_VERSION", 3.0).get_signed()
            # unsigned, from the partner's own address: no ack, no effect
            unsigned = _command(_encoder(), sysid, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1, 21196)
            c.conn.port.sendto(unsigned, port)
            assert _acks(c, mav.MAV_CMD_COMPONENT_ARM_DISARM, 2.0) == 0
            hb = c.recv("HEARTBEAT", 3.0, lambda m: m.get_srcSystem() == sysid)
            assert not hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED
            # signed with another key
            wrong = _command(_encoder(bytes(range(32)), link_id=2), sysid,
                             mav.MAV_CMD_COMPONENT_ARM_DISARM, 1, 21196)
            c.conn.port.sendto(wrong, port)
            assert _acks(c, mav.MAV_CMD_COMPONENT_ARM_DISARM, 2.0) == 0
            # a signed packet captured and sent again: the first copy works, the replay not
            captured = _command(_encoder(KEY, link_id=3), sysid, mav.MAV_CMD_REQUEST_MESSAGE,
                                version)
            c.conn.port.sendto(captured, port)
            assert _acks(c, mav.MAV_CMD_REQUEST_MESSAGE, 1.5) == 1
            c.conn.port.sendto(captured, port)
            assert _acks(c, mav.MAV_CMD_REQUEST_MESSAGE, 1.5) == 0
            # a recording from over a minute ago, on a stream the SITL has not seen
            old = _command(_encoder(KEY, link_id=4, timestamp=now_ticks() - 2 * NEW_STREAM_WINDOW),
                           sysid, mav.MAV_CMD_REQUEST_MESSAGE, version)
            c.conn.port.sendto(old, port)
            assert _acks(c, mav.MAV_CMD_REQUEST_MESSAGE, 1.5) == 0
            # the vehicle still obeys its key holder
            assert c.command(sysid, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
            hb = c.recv("HEARTBEAT", 3.0, lambda m: m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
            assert c.command(sysid, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0).result == 0
        finally:
            c.close()
    log = "\n".join(sitl.output)
    assert "MAVLink signing on" in log
    for reason in ("unsigned COMMAND_LONG", "bad signature COMMAND_LONG",
                   "replayed (timestamp not newer) COMMAND_LONG", "too old"):
        assert reason in log, reason


@pytest.mark.mavlink
def test_setup_signing_stores_the_key_and_only_a_signed_blank_key_turns_it_off(
        tmp_path: Path) -> None:
    keyfile = tmp_path / "mavlink-signing-key.bin"  # absent: signing off, as PX4 without a key
    with sitl_process("--signing-key", str(keyfile), instance=62) as sitl:
        c = MavClient.offboard(sitl)
        sysid = sitl.system_id
        port = ("127.0.0.1", sitl.offboard_port)
        try:
            c.heartbeat()
            assert not c.recv("HEARTBEAT", 10.0, lambda m: m.get_srcSystem() == sysid).get_signed()
            assert c.command(sysid, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0).result == 0  # unsigned ok
            start = now_ticks()
            c.mav.setup_signing_send(sysid, 1, list(KEY), start)
            c.conn.setup_signing(KEY, sign_outgoing=False, link_id=5,
                                 allow_unsigned_callback=lambda _m, _id: False)
            assert c.recv("HEARTBEAT", 3.0, lambda m: m.get_srcSystem() == sysid).get_signed()
            stored = keyfile.read_bytes()
            assert stored[:32] == KEY
            assert struct.unpack("<Q", stored[32:])[0] >= start
            assert keyfile.stat().st_mode & 0o077 == 0  # the owner's alone, as PX4's 0600
            c.conn.port.sendto(_command(_encoder(), sysid, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0),
                               port)
            assert _acks(c, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1.5) == 0  # unsigned now refused
            blank = mav.MAVLink_setup_signing_message(sysid, 1, [0] * 32, 0)
            c.conn.port.sendto(bytes(blank.pack(_encoder())), port)  # unsigned: refused
            assert c.recv("HEARTBEAT", 3.0, lambda m: m.get_srcSystem() == sysid).get_signed()
            c.conn.port.sendto(bytes(blank.pack(_encoder(KEY, link_id=6))), port)
            c.conn.disable_signing()
            assert not c.recv("HEARTBEAT", 3.0, lambda m: m.get_srcSystem() == sysid).get_signed()
            assert keyfile.read_bytes() == bytes(40)
        finally:
            c.close()


# ---------------------------------------------------------------------- live: a pause
@pytest.mark.mavlink
def test_after_a_pause_of_the_process_queued_setpoints_are_not_flown() -> None:
    """SIGSTOP for 3 s while the companion streams a path forward, then SIGCONT: the pause is an
    offboard loss (here COM_OBL_RC_ACT = 5, Hold), and the 3 s of queued setpoints are not
    flown in a burst: the vehicle stays where it was."""
    with sitl_process(instance=63) as sitl:
        c = MavClient.offboard(sitl)
        sysid = sitl.system_id
        ref = {"x": 0.0, "t0": None}

        def stream() -> None:
            if ref["t0"] is not None:
                ref["x"] = 0.8 * (time.monotonic() - float(ref["t0"]))
            c.mav.set_position_target_local_ned_send(0, sysid, 1, 1, POS_ONLY, ref["x"], 0.0,
                                                     -2.0, 0, 0, 0, 0, 0, 0, 0.0, 0.0)

        try:
            c.heartbeat()
            c.recv("HEARTBEAT", 10.0, lambda m: m.get_srcSystem() == sysid)
            c.mav.param_set_send(sysid, 1, b"COM_OBL_RC_ACT", struct.unpack("<f", struct.pack(
                "<i", 5))[0], mav.MAV_PARAM_TYPE_INT32)
            c.recv("PARAM_VALUE", 3.0, lambda m: m.param_id == "COM_OBL_RC_ACT")
            assert c.command(sysid, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1, every=stream).result == 0
            assert c.command(sysid, mav.MAV_CMD_DO_SET_MODE, 129, 6, 0, every=stream).result == 0
            c.wait_for(lambda: (m := c.last("LOCAL_POSITION_NED")) is not None
                       and math.dist((m.x, m.y, m.z), (0.0, 0.0, -2.0)) < 0.1, 20.0, every=stream)
            ref["t0"] = time.monotonic()
            end = time.monotonic() + 2.0
            while time.monotonic() < end:  # flying the path forward
                c.recv("LOCAL_POSITION_NED", 1.0, every=stream)
            before = c.last("LOCAL_POSITION_NED").x
            sitl.proc.send_signal(signal.SIGSTOP)
            end = time.monotonic() + 3.0
            while time.monotonic() < end:  # the companion keeps streaming, 20 Hz
                stream()
                time.sleep(0.05)
            sitl.proc.send_signal(signal.SIGCONT)
            ahead = ref["x"] - before  # where the queued setpoints would take it
            xs = []
            end = time.monotonic() + 3.0
            while time.monotonic() < end:
                xs.append(c.recv("LOCAL_POSITION_NED", 1.0, every=stream).x)
            hb = c.recv("HEARTBEAT", 3.0, lambda m: m.get_srcSystem() == sysid, every=stream)
            texts = [m.text for m in c.seen if m.get_type() == "STATUSTEXT"]
        finally:
            c.close()
    jump = max(abs(x - before) for x in xs)
    print(f"at the resume the setpoints were {ahead:.2f} m ahead of the vehicle; it moved "
          f"{jump:.2f} m in the 3 s after the pause")
    assert ahead > 2.0  # the companion's setpoints were metres ahead
    assert jump < 0.5, f"the vehicle moved {jump:.2f} m after the pause:\n" + "\n".join(sitl.output)
    log = "\n".join(sitl.output)
    assert "the process stood still for 3." in log, log
    assert hb.custom_mode == HOLD_MODE
    assert any(t.startswith("Failsafe activated: offboard lost") for t in texts), texts


# ---------------------------------------------------------------- in process: a drain
def _setpoint_frame(sysid: int) -> bytes:
    return bytes(mav.MAVLink_set_position_target_local_ned_message(
        0, sysid, 1, mav.MAV_FRAME_LOCAL_NED, POS_ONLY, 0.0, 3.0, -1.0,
        0, 0, 0, 0, 0, 0, 0, 0).pack(_encoder()))


async def _queued_flood(count: int, monkeypatch: pytest.MonkeyPatch) -> tuple[SitlServer, Link]:
    """An in-process SITL on real sockets whose offboard socket holds `count` setpoints the
    event loop has not read yet, and whose loop last ran 0.6 s ago (a stall)."""
    server = SitlServer(ServerOptions(instance=65))
    await server.start()
    link = server.links["offboard"]
    monkeypatch.setattr(link, "datagram_received", lambda *_: None)  # the queue stays queued
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for _ in range(count):
            s.sendto(_setpoint_frame(server.system_id), ("127.0.0.1", server.options.ports["offboard"][0]))
    server._awake = asyncio.get_running_loop().time() - 0.6
    return server, link


async def test_a_drain_stops_at_its_wall_budget_and_leaves_the_rest_to_the_loop(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """A flood refills the socket as fast as it is read: the drain after a stall reads for
    DRAIN_BUDGET_S at most (here 0 s: none read) and returns; the loop serves the rest."""
    server, link = await _queued_flood(200, monkeypatch)
    try:
        monkeypatch.setattr(sitl_link, "DRAIN_BUDGET_S", 0.0)
        count, newest = link.drain()
        assert (count, newest) == (0, None)
        monkeypatch.setattr(sitl_link, "DRAIN_BUDGET_S", 5.0)
        count, newest = link.drain()
        assert count == 200  # all of them once there is time
        assert newest is not None
        assert link.stale_setpoints == 199
    finally:
        server.close()


async def test_the_time_a_drain_takes_is_not_the_next_stall(monkeypatch: pytest.MonkeyPatch) -> None:
    """A drain as slow as a flood on a loaded machine (0.6 s here, beyond the 0.5 s that mean a
    stall) is work, not a pause: the check right after it finds no second stall, so the
    setpoint is not aged twice towards COM_OF_LOSS_T (CI once saw an offboard failsafe so)."""
    server, link = await _queued_flood(20, monkeypatch)
    try:
        drain = link.drain

        def slow_drain(*args: Any) -> tuple[int, Any]:
            out = drain(*args)
            time.sleep(0.6)
            return out

        monkeypatch.setattr(link, "drain", slow_drain)
        assert server._stall_check()
        assert server.stalls == 1
        assert not server._stall_check()
        assert server.stalls == 1
    finally:
        server.close()


# ---------------------------------------------------------------------- live: latency
@pytest.mark.mavlink
def test_the_link_delay_is_what_was_asked_for() -> None:
    """--link-delay-ms 200 --link-jitter-ms 20 --link-delay-in: SYSTEM_TIME carries the SITL's
    wall clock when sent, so the client's receive time against it is the outgoing latency; a
    PING's round trip crosses the link both ways. Nothing overtakes. The two processes'
    scheduling on a loaded machine only ever adds latency, so the lower quartile is the figure
    held to 10 % (the median is printed beside it)."""
    delay_s, jitter_s = 0.2, 0.02
    with sitl_process("--link-delay-ms", "200", "--link-jitter-ms", "20", "--link-delay-in",
                      instance=64) as sitl:
        c = MavClient.offboard(sitl)
        sysid = sitl.system_id
        try:
            c.heartbeat()
            c.recv("HEARTBEAT", 10.0, lambda m: m.get_srcSystem() == sysid)
            ack = c.command(sysid, mav.MAV_CMD_SET_MESSAGE_INTERVAL,
                            float(mav.MAVLINK_MSG_ID_SYSTEM_TIME), 50_000.0)
            assert ack.result == 0
            delays, boots, trips = [], [], []
            pings: dict[int, float] = {}  # seq -> when sent
            next_ping = time.monotonic()
            end = time.monotonic() + 6.0
            sent = 0
            while time.monotonic() < end:
                if time.monotonic() >= next_ping and sent < 25:
                    pings[sent] = time.monotonic()
                    c.mav.ping_send(int(time.time() * 1e6), sent, 0, 0)
                    sent += 1
                    next_ping += 0.2
                msg = c.conn.recv_match(blocking=True, timeout=0.01)
                now, mono = time.time(), time.monotonic()
                if msg is None:
                    continue
                kind = msg.get_type()
                if kind == "SYSTEM_TIME":
                    delays.append(now - msg.time_unix_usec / 1e6)
                elif kind == "LOCAL_POSITION_NED":
                    boots.append(msg.time_boot_ms)
                elif kind == "PING" and msg.seq in pings:
                    trips.append(mono - pings.pop(msg.seq))
        finally:
            c.close()
    median = statistics.median(delays)
    p5, p25, p75 = (statistics.quantiles(delays, n=20)[i] for i in (0, 4, 14))
    trip25, trip = statistics.quantiles(trips, n=4)[0], statistics.median(trips)
    print(f"{len(delays)} SYSTEM_TIME samples: delay lower quartile {p25 * 1e3:.1f} ms, median "
          f"{median * 1e3:.1f} ms, 5 % {p5 * 1e3:.1f} ms, range {min(delays) * 1e3:.1f}.."
          f"{max(delays) * 1e3:.1f} ms (asked 200 +/- 20); {len(trips)} PING round trips: "
          f"lower quartile {trip25 * 1e3:.1f} ms, median {trip * 1e3:.1f} ms (asked 2 x 200)")
    assert len(delays) > 50
    assert p25 == pytest.approx(delay_s, rel=0.10)
    assert min(delays) > delay_s - jitter_s - 0.005  # never early
    assert p75 - p5 > jitter_s / 2  # the jitter is there
    assert len(trips) >= 20
    assert trip25 == pytest.approx(2 * delay_s, rel=0.10)  # both ways
    assert boots == sorted(boots)  # nothing overtakes


def test_link_options_out_of_range_exit_2_with_the_reason(tmp_path: Path) -> None:
    bad_key = tmp_path / "k"
    bad_key.write_bytes(b"short")
    for args, message in ((["--link-delay-ms", "10", "--link-jitter-ms", "20"],
                           "link jitter must lie in [0, delay]"),
                          (["--link-delay-ms", "9000"], "link delay must lie in [0, 5000] ms"),
                          (["--signing-key", str(bad_key)], f"signing key {bad_key}: 5 bytes")):
        result = subprocess.run([sys.executable, "-m", "sitl", "run", "--instance", "65", *args],
                                capture_output=True, text=True, timeout=120, check=False)
        assert result.returncode == 2, result.stderr
        assert message in result.stderr
