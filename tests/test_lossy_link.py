"""A lossy, slow link between the companion and the autopilot (issue 13): 20 % of the datagrams
lost and 50 ms of delay each way, through a UDP relay of the test's own. The flight completes
or ends in a commanded safe state; never armed and left to the autopilot's failsafe."""

from __future__ import annotations

import heapq
import random
import select
import socket
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from companion.flight.fly import FlightConfig, FlightEnded, FlightError, fly
from companion.flight.supervisor import ENDINGS
from companion.mission import load_mission
from sitl.mavlink.modes import FlightMode
from tests.support import SitlProcess, sitl_process
from tests.test_flight_supervisor import SLALOM, sitl_mode

pytestmark = pytest.mark.mavlink

INSTANCE = 49
# Real time: at 2x the SITL's 1 s offboard timeout (simulated) is 0.5 s of wall time, and in CI a
# flight through the relay (a thread of this process, sharing its GIL with the companion) once
# went that long without a setpoint and was returned by the SITL's failsafe.
SPEED = 1.0
RELAY_IN = 15640 + INSTANCE  # where the SITL's offboard link sends (its latched partner)
MAVSDK_PORT = 15740 + INSTANCE  # where the companion listens


class LossyRelay(threading.Thread):
    """SITL <-> companion, each datagram dropped with probability `loss` (seeded) or held for
    `delay_s`, order kept. Stops when asked (bounded: at most `max_s` seconds)."""

    def __init__(self, sitl_port: int, loss: float, delay_s: float, max_s: float = 120.0,
                 drop: Callable[[bytes], bool] = lambda _d: False) -> None:
        super().__init__(daemon=True)
        self.sitl_port, self.loss, self.delay_s, self.max_s = sitl_port, loss, delay_s, max_s
        self.drop = drop  # the SITL's datagrams this relay never passes on
        self.rng = random.Random(13)
        self.a = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # faces the SITL
        self.a.bind(("127.0.0.1", RELAY_IN))
        self.b = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # faces the companion
        self.b.bind(("127.0.0.1", 0))
        self.stop = threading.Event()
        self.passed = self.dropped = 0

    def run(self) -> None:
        queue: list[tuple[float, int, socket.socket, bytes, tuple[str, int]]] = []
        n, end = 0, time.monotonic() + self.max_s
        to_sitl = ("127.0.0.1", self.sitl_port)
        to_companion = ("127.0.0.1", MAVSDK_PORT)
        while not self.stop.is_set() and time.monotonic() < end:
            wait = max(0.0, min(0.01, queue[0][0] - time.monotonic())) if queue else 0.01
            ready, _, _ = select.select([self.a, self.b], [], [], wait)
            for sock in ready:
                data, _ = sock.recvfrom(65535)
                if self.rng.random() < self.loss or (sock is self.a and self.drop(data)):
                    self.dropped += 1
                    continue
                out, dest = (self.b, to_companion) if sock is self.a else (self.a, to_sitl)
                n += 1
                heapq.heappush(queue, (time.monotonic() + self.delay_s, n, out, data, dest))
            while queue and queue[0][0] <= time.monotonic():
                _, _, out, data, dest = heapq.heappop(queue)
                out.sendto(data, dest)
                self.passed += 1
        self.a.close()
        self.b.close()


@pytest.mark.parametrize(("loss", "delay_s"), [(0.2, 0.05), (0.6, 0.15)])
async def test_a_lossy_slow_link_ends_in_a_completed_flight_or_a_safe_state(
        tmp_path: Path, loss: float, delay_s: float) -> None:
    with sitl_process(speed=SPEED, instance=INSTANCE, mavsdk_port=RELAY_IN) as sitl:
        relay = LossyRelay(sitl.offboard_port, loss, delay_s)
        relay.start()
        cfg = FlightConfig(url=f"udpin://0.0.0.0:{MAVSDK_PORT}", mission=load_mission(SLALOM),
                           method="none", log_dir=tmp_path, time_scale=SPEED)
        try:
            result = await fly(cfg)
            ended, kind = result.ended_by, "completed"
        except FlightEnded as exc:
            ended, kind = str(exc), exc.kind
        except FlightError as exc:  # refused before arming: nothing flew
            ended, kind = str(exc), "refused"
        finally:
            relay.stop.set()
            relay.join(timeout=5.0)
        assert relay.dropped > 0  # the link really lost datagrams
        assert relay.passed > 100
        # the SITL, seen from its (unimpaired) GCS link: landed or on its way, or holding
        mode, armed = sitl_mode(sitl)
    print(f"loss {loss:.0%}, delay {delay_s * 1e3:.0f} ms: {kind} ({ended}); relay passed "
          f"{relay.passed}, dropped {relay.dropped}; SITL then {mode}, armed {armed}")
    if kind == "refused":
        assert not armed, (mode, ended)
    else:
        assert kind == "completed" or ENDINGS[kind].action in ("hold", "land"), (kind, ended)
        assert not armed or mode in (FlightMode.AUTO_LAND, FlightMode.AUTO_LOITER), (mode, ended)


async def test_a_hostile_flood_while_flying_completes_close_to_clean_or_ends_in_hold(
        tmp_path: Path) -> None:
    """Issue 2's hostile packets, 100,000 of them at the offboard port during the mission:
    the flight completes within 1.5 times its clean deviation, or ends in Hold; never `mission
    done` far off the path. The flood holds force-disarm commands from another system, which an
    autopilot without signing obeys (PX4 does): then the companion reports outside control
    and commands nothing (signing, docs/sitl.md, is the defence)."""
    import random as rnd  # noqa: PLC0415

    from tests.test_hostile_input import hostile_packets  # noqa: PLC0415

    packets = hostile_packets(rnd.Random(2), INSTANCE + 1, 100_000)
    with sitl_process(speed=SPEED, instance=INSTANCE, mavsdk_port=MAVSDK_PORT) as sitl:
        cfg = FlightConfig(url=f"udpin://0.0.0.0:{MAVSDK_PORT}", mission=load_mission(SLALOM),
                           method="none", log_dir=tmp_path / "clean", time_scale=SPEED)
        clean = await fly(cfg)
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sent = [0]
        stop = threading.Event()
        flooders: list[threading.Thread] = []

        def flood(line: str) -> None:
            if not line.startswith("flying"):
                return

            def run() -> None:
                for p in packets:
                    if stop.is_set():
                        return
                    sock.sendto(p, ("127.0.0.1", sitl.offboard_port))
                    sent[0] += 1
            flooders.append(threading.Thread(target=run, daemon=True))
            flooders[-1].start()

        hostile = FlightConfig(url=cfg.url, mission=cfg.mission, method="none",
                               log_dir=tmp_path / "flood", time_scale=SPEED)
        reason = ""
        try:
            result = await fly(hostile, progress=flood)
            kind = "completed"
        except FlightEnded as exc:
            result, kind, reason = None, exc.kind, str(exc)
        finally:
            stop.set()
            for t in flooders:
                t.join(timeout=5.0)
            sock.close()
    print(f"clean {clean.avg_dev_cm:.2f} cm; flooded ({sent[0]} packets): {kind} {reason}"
          + (f" {result.avg_dev_cm:.2f} cm, max {result.max_dev_cm:.2f}" if result else ""))
    assert sent[0] > 5_000  # the flood was on before the flight ended
    if result is not None:
        assert result.avg_dev_cm <= 1.5 * clean.avg_dev_cm
        assert result.max_dev_cm < 100.0  # inside the corridor all along
    elif kind == "outside-control":
        assert "disarmed" in reason or "mode" in reason, reason
        assert "nothing commanded" in reason
    else:
        assert ENDINGS[kind].action == "hold", (kind, reason)


@contextmanager
def dropping(drop: Callable[[bytes], bool], log_dir: Path) -> Iterator[
        tuple[SitlProcess, LossyRelay, FlightConfig]]:
    """A SITL behind a relay that loses nothing but what `drop` picks, and the flight's config."""
    with sitl_process(speed=SPEED, instance=INSTANCE, mavsdk_port=RELAY_IN) as sitl:
        relay = LossyRelay(sitl.offboard_port, 0.0, 0.0, drop=drop)
        relay.start()
        cfg = FlightConfig(url=f"udpin://0.0.0.0:{MAVSDK_PORT}", mission=load_mission(SLALOM),
                           method="none", log_dir=log_dir, time_scale=SPEED)
        try:
            yield sitl, relay, cfg
        finally:
            relay.stop.set()
            relay.join(timeout=5.0)


def arm_ack(data: bytes) -> bool:
    """A MAVLink 2 COMMAND_ACK (77) for MAV_CMD_COMPONENT_ARM_DISARM (400)."""
    if len(data) < 12 or data[0] != 0xFD:
        return False
    msgid = int.from_bytes(data[7:10], "little")
    return msgid == 77 and int.from_bytes(data[10:12], "little") == 400


async def test_an_arm_whose_answer_is_lost_is_not_taken_for_a_refusal(tmp_path: Path) -> None:
    """Every COMMAND_ACK of the arm lost on the way back: MAVSDK reports TIMEOUT though the
    autopilot armed. Taken for a refusal, the companion walked away from an armed vehicle
    ("refusing to take off: arm refused: TIMEOUT", the SITL armed in Hold, seen in CI with
    60 % loss); the HEARTBEAT's armed flag decides, and an armed vehicle is landed."""
    with dropping(arm_ack, tmp_path) as (sitl, relay, cfg):
        with pytest.raises(FlightEnded) as ended:
            await fly(cfg)
        assert relay.dropped >= 1  # the acks, and nothing else
        for _ in range(20):  # HEARTBEATs at 1 Hz: the Land's touchdown and disarm
            mode, armed = sitl_mode(sitl)
            if not armed:
                break
    print(f"{ended.value.kind}: {ended.value}; SITL after: {mode}, armed {armed}")
    assert ended.value.kind == "takeoff"  # the take-off failed: Land commanded (exit 8)
    assert "arm refused: TIMEOUT" in str(ended.value)
    assert not armed, mode  # landed and disarmed


def heartbeat(data: bytes) -> bool:
    """A MAVLink 2 HEARTBEAT (0)."""
    return len(data) >= 10 and data[0] == 0xFD and int.from_bytes(data[7:10], "little") == 0


async def test_an_unanswered_arm_no_heartbeat_showed_armed_is_disarmed_to_make_sure(
        tmp_path: Path) -> None:
    """The arm's COMMAND_ACKs lost and, from then on for 5.5 s, every HEARTBEAT too (MAVSDK's
    2 s of retries, then the companion's 3 s look for the armed flag): the companion cannot tell
    whether the vehicle armed. It armed. Refusing and walking away left it armed in Hold (CI, 60 %
    loss); the companion disarms to make sure, which on the ground is safe either way."""
    lost_from: list[float] = []

    def drop(data: bytes) -> bool:
        since = time.monotonic() - lost_from[0] if lost_from else 0.0
        if arm_ack(data) and since < 2.5:  # the arm's (and its retries'), not the later disarm's
            lost_from.append(time.monotonic())
            return True
        return bool(lost_from) and heartbeat(data) and since < 5.5

    with dropping(drop, tmp_path) as (sitl, relay, cfg):
        with pytest.raises(FlightError) as refused:
            await fly(cfg)
        mode, armed = sitl_mode(sitl)
    print(f"{refused.value}; SITL after: {mode}, armed {armed}; {relay.dropped} dropped")
    assert lost_from  # the arm was asked and its answer lost
    assert "arm refused: TIMEOUT" in str(refused.value)
    assert "disarmed to make sure" in str(refused.value)
    assert not armed, mode
