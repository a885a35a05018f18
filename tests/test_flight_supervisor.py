"""Every way a flight can end, against `sitl run` as a subprocess: one safe end each.

Each test breaks a flight for real (a killed process, a full disk, a second MAVLink client
taking over, a flood of hostile setpoints) and asserts the end: the SITL's mode read back over
MAVLink, the reason raised, logged or published, the exit code, and no process left behind.
SITL instances 40-49, 16 and 17 (this file's own UDP ports).
"""

from __future__ import annotations

import asyncio
import dataclasses
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from contextlib import AbstractContextManager
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mav

from companion.cli import main
from companion.evaluation.ulog_truth import load_truth_csv
from companion.flight import link as link_module
from companion.flight.flightlog import read_log
from companion.flight.fly import FlightConfig, FlightEnded, fly
from companion.flight.sitlproc import SitlProcess
from companion.mission import load_mission
from companion.tracker import Command, Tracker
from sitl.mavlink.modes import FlightMode
from tests.broker import listening, mosquitto
from tests.mavclient import MavClient
from tests.support import OFFBOARD_LOSS_WALL_S, sitl_process

pytestmark = pytest.mark.mavlink
ROOT = Path(__file__).resolve().parents[1]
SLALOM = ROOT / "missions" / "paper-slalom.yaml"
SPEED = 3.0
FORCE = 21196  # COMPONENT_ARM_DISARM param2: disarm in the air
# MAVSDK ports of these instances (40-49) away from PX4's 14540 + i: that would be 14580-14589,
# the offboard ports of instances 0-9 that the other tests and the benchmarks use
MAVSDK_BASE = 15540


# ---------------------------------------------------------------- helpers
def own_sitl(instance: int, *args: str) -> AbstractContextManager[SitlProcess]:
    return sitl_process(*args, speed=SPEED, instance=instance,
                        mavsdk_port=MAVSDK_BASE + instance)


def descendants(pid: int) -> set[int]:
    """Every process below `pid`, from /proc (psutil is not a dependency)."""
    children: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
        except OSError:
            continue  # gone meanwhile
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        children.setdefault(ppid, []).append(int(entry))
    found, todo = set(), [pid]
    while todo:
        for c in children.get(todo.pop(), []):
            found.add(c)
            todo.append(c)
    return found


def alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"  # a zombie has exited; only its parent's wait is missing


def cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""


def relearn_workers() -> set[int]:
    """This process's relearn workers (spawned; the resource tracker aside)."""
    return {p for p in descendants(os.getpid())
            if "spawn_main" in cmdline(p) and alive(p)}


_GCS: dict[int, tuple[MavClient, threading.Lock]] = {}


def gcs_client(sitl: SitlProcess) -> tuple[MavClient, threading.Lock]:
    """The one ground station of this SITL's GCS link, shared by the test's threads: the link
    latches its first sender and answers only it (as PX4), so a second client hears nothing."""
    if sitl.gcs_port not in _GCS:
        _GCS[sitl.gcs_port] = (MavClient(sitl.gcs_port), threading.Lock())
    return _GCS[sitl.gcs_port]


def gcs_command(sitl: SitlProcess, command: int, *params: float) -> Any:
    gcs, lock = gcs_client(sitl)
    with lock:
        return gcs.command(sitl.system_id, command, *params)


def sitl_mode(sitl: SitlProcess) -> tuple[FlightMode | None, bool]:
    """The SITL's flight mode and armed state, from its HEARTBEAT on the GCS link."""
    gcs, lock = gcs_client(sitl)
    with lock:
        gcs.heartbeat()
        hb = gcs.recv("HEARTBEAT", 5.0, lambda m: m.get_srcSystem() == sitl.system_id,
                      every=gcs.heartbeat)
    mode = next((m for m in FlightMode if m.custom_mode == hb.custom_mode), None)
    return mode, bool(hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)


class Heartbeats:
    """The SITL's (mode, armed) from every HEARTBEAT on the GCS link, in a thread, while open:
    what the vehicle did after an outside command, not only where it ended."""

    def __init__(self, sitl: SitlProcess) -> None:
        self.sitl, self.seen = sitl, []  # type: ignore[var-annotated]
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self) -> list[tuple[FlightMode | None, bool]]:
        self._thread.start()
        return self.seen

    def __exit__(self, *_exc: object) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)

    def _run(self) -> None:
        gcs, lock = gcs_client(self.sitl)
        while not self._stop.is_set():
            try:
                with lock:
                    gcs.heartbeat()
                    hb = gcs.recv("HEARTBEAT", 0.3,
                                  lambda m: m.get_srcSystem() == self.sitl.system_id)
            except TimeoutError:
                continue
            mode = next((m for m in FlightMode if m.custom_mode == hb.custom_mode), None)
            self.seen.append((mode, bool(hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)))


def after(seen: list[tuple[FlightMode | None, bool]],
          first: Callable[[tuple[FlightMode | None, bool]], bool]) -> list[tuple[FlightMode | None, bool]]:
    """The heartbeats from the first meeting `first` on."""
    k = next(i for i, hb in enumerate(seen) if first(hb))
    return seen[k:]


def at_mission(after_s: float, action: Callable[[], None]) -> Callable[[str], None]:
    """A progress callback that runs `action` in a thread `after_s` wall seconds into the
    mission (its `flying ...` stage)."""
    def progress(line: str) -> None:
        if line.startswith("flying"):
            threading.Timer(after_s, action).start()
    return progress


def flight(sitl: SitlProcess, tmp: Path, method: str = "none", **kw: object) -> FlightConfig:
    return FlightConfig(url=sitl.mavsdk_url, mission=load_mission(SLALOM), method=method,
                        log_dir=tmp, time_scale=SPEED, **kw)  # type: ignore[arg-type]


def companion_fly(sitl: SitlProcess, tmp: Path, *args: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "companion", "fly", str(SLALOM), "--url", sitl.mavsdk_url,
         "--speed", str(SPEED), "--log", str(tmp), *args],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def until_mission(proc: subprocess.Popen[str]) -> None:
    assert proc.stdout is not None
    for line in proc.stdout:
        if "flying paper-slalom" in line:
            return
    raise AssertionError(f"no mission: {proc.communicate(timeout=10)}")


# ---------------------------------------------------------------- before arming
def test_an_unwritable_log_directory_is_refused_before_connecting(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory\n")
    start = time.monotonic()
    code = main(["fly", str(SLALOM), "--method", "none", "--url", "udpin://0.0.0.0:15589",
                 "--log", str(blocker / "logs")])
    assert code == 2
    err = capsys.readouterr().err
    assert f"the flight log directory {blocker / 'logs'} is not writable (ENOTDIR" in err
    assert time.monotonic() - start < 30  # it never waited for an autopilot


# ---------------------------------------------------------------- the companion's own failures
async def test_the_relearn_worker_killed_mid_flight_is_replaced_and_the_flight_completes(
        tmp_path: Path) -> None:
    killed: list[int] = []
    later: set[int] = set()  # worker pids seen after the kill
    done = threading.Event()

    def kill_worker() -> None:
        for pid in relearn_workers():
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)
        while not done.wait(0.1):
            later.update(relearn_workers())

    with own_sitl(40, "--scenario", str(ROOT / "params" / "scenarios" / "f1star.yaml")) as sitl:
        try:
            r = await fly(flight(sitl, tmp_path, "paper"), progress=at_mission(0.5, kill_worker))
        finally:
            done.set()
    # whether the new worker is ready before the mission ends depends on the machine's load
    # (a spawn and its imports: 2-8 s measured); that it relearns: tests/test_relearner.py
    print(f"paper: {r.relearns} relearns around the lost worker, avg {r.avg_dev_cm:.2f} cm; "
          f"workers after the kill: {sorted(later)}")
    assert len(killed) == 1
    assert r.ended_by == "mission"  # flown to the end action
    assert r.relearn_workers_lost == 1
    _, cols = read_log(r.log)
    assert len(cols["t"]) == r.steps >= 220  # every step of the mission flown and logged
    assert later - set(killed), "the worker was not replaced"
    assert not alive(killed[0])
    deadline = time.monotonic() + 5.0  # the new worker ends after its last job
    while relearn_workers() and time.monotonic() < deadline:  # noqa: ASYNC110 - /proc has no event
        await asyncio.sleep(0.1)
    assert relearn_workers() == set()


async def test_a_full_disk_mid_flight_ends_in_hold(tmp_path: Path) -> None:
    """The log directory takes files (the pre-arm probe passes) but the log itself is
    /dev/full: its first flush, a second into the mission, fails with ENOSPC."""
    logs = tmp_path / "logs"
    logs.mkdir()
    (logs / "vehicle_paper-slalom_none_none.csv").symlink_to("/dev/full")
    with own_sitl(41) as sitl:
        with pytest.raises(FlightEnded) as ended:
            await fly(flight(sitl, logs))
        mode, armed = sitl_mode(sitl)
    assert ended.value.kind == "failure"
    assert ended.value.exit_code == 6
    assert "the flight log" in str(ended.value)
    assert "No space left on device" in str(ended.value)
    # Hold, or Land where the flood swallowed the Hold requests (the CI once lost all four of
    # MAVSDK's tries): the supervisor retries while telemetry arrives (tests/test_safe_action.py)
    done = re.search(r": commanded (Hold|Land)", str(ended.value))
    assert done, ended.value
    shown = {"Hold": FlightMode.AUTO_LOITER, "Land": FlightMode.AUTO_LAND}[done.group(1)]
    assert (mode, armed) == (shown, True)


async def test_a_control_task_that_dies_ends_in_hold(tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    """A bug in a step (here: an exception 40 steps into the mission) is not a crash."""
    real = Tracker.command
    calls = {"n": 0}

    def command(self: Tracker) -> Command:
        calls["n"] += 1
        if calls["n"] == 40:
            raise ZeroDivisionError("a bug")
        return real(self)

    monkeypatch.setattr(Tracker, "command", command)
    with own_sitl(42) as sitl:
        with pytest.raises(FlightEnded, match=r"the control task died: ZeroDivisionError: a bug: "
                                              r"commanded Hold") as ended:
            await fly(flight(sitl, tmp_path))
        mode, armed = sitl_mode(sitl)
    assert ended.value.exit_code == 6
    assert (mode, armed) == (FlightMode.AUTO_LOITER, True)


async def test_a_hold_from_chattering_setpoints_is_taken_over_at_rest(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Hold takes over from the last setpoint's motion (PX4's FlightTaskAuto, emulated by the
    SITL: sitl/mavlink/navigator.py Brake): a control task that dies while its velocity
    setpoints flip +-1 m/s in z every step (best's correction fed forward on PX4) would leave
    the vehicle climbing for metres (PX4 SIH climbed 2.7 m on Ctrl-C). The ending streams the
    vehicle's position at rest first (link.REST_S): on the truth, no climb."""
    real = Tracker.command
    calls = {"n": 0}

    def command(self: Tracker) -> Command:
        calls["n"] += 1
        if calls["n"] == 60:
            raise ZeroDivisionError("a bug")
        cmd = real(self)
        kick = np.array([0.0, 0.0, -1.0 if calls["n"] % 2 else 1.0])  # the last one: up
        return dataclasses.replace(cmd, r_v=cmd.r_v + kick)

    monkeypatch.setattr(Tracker, "command", command)
    truth = tmp_path / "truth.csv"
    with own_sitl(39, "--truth-log", str(truth)) as sitl:
        with pytest.raises(FlightEnded, match="commanded Hold") as ended:
            await fly(flight(sitl, tmp_path))
        await asyncio.sleep(9.0 / SPEED)  # 9 simulated s in Hold
        mode, armed = sitl_mode(sitl)
    assert ended.value.exit_code == 6
    assert (mode, armed) == (FlightMode.AUTO_LOITER, True)
    height = -load_truth_csv(truth).truth[:, 2]  # m above the origin (home, on our SITL)
    # the mission flies at 1 m; the flipping setpoints shake it by centimetres
    assert height.max() < 1.3, height.max()


async def test_a_denied_offboard_start_is_retried_then_lands(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """No setpoint reaches MAVSDK before start(): it refuses (NO_SETPOINT_SET) each of the
    three attempts, and the vehicle, armed and in the air, is landed."""
    async def no_send(self: link_module.FCLink, r: object, r_v: object,
                      yaw_deg: float = 0.0) -> None:
        return None

    monkeypatch.setattr(link_module.FCLink, "send", no_send)
    with own_sitl(43) as sitl:
        with pytest.raises(FlightEnded) as ended:
            await fly(flight(sitl, tmp_path))
        mode, _ = sitl_mode(sitl)
    assert ended.value.kind == "takeoff"
    assert ended.value.exit_code == 8
    assert "offboard start failed 3 times" in str(ended.value)
    assert str(ended.value).endswith("commanded Land")
    assert mode == FlightMode.AUTO_LAND


# ---------------------------------------------------------------- the end
async def test_the_end_action_takes_over_a_vehicle_held_at_rest(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Before the mission's Land, the last position setpoint is held at zero velocity until the
    vehicle is slow: PX4's Land starts from the setpoint it takes over, and after a velocity
    setpoint of 1 m/s upwards (best's correction fed forward) it climbed 1-3 m on PX4 SIH."""
    sent: list[tuple[np.ndarray, np.ndarray]] = []
    landed_after: list[int] = []
    real_send, real_land = link_module.FCLink.send, link_module.FCLink.land

    async def send(self: link_module.FCLink, r: Any, r_v: Any, yaw_deg: float = 0.0) -> None:
        sent.append((np.array(r, dtype=float), np.array(r_v, dtype=float)))
        await real_send(self, r, r_v, yaw_deg)

    async def land(self: link_module.FCLink, *a: Any, **kw: Any) -> None:
        landed_after.append(len(sent))
        await real_land(self, *a, **kw)

    monkeypatch.setattr(link_module.FCLink, "send", send)
    monkeypatch.setattr(link_module.FCLink, "land", land)
    with own_sitl(17) as sitl:
        result = await fly(flight(sitl, tmp_path, method="best"))
    assert result.ended_by == "mission"
    assert len(landed_after) == 1
    before = sent[:landed_after[0]]
    k = len(before)
    while k and not before[k - 1][1].any():
        k -= 1
    braked = before[k:]  # the zero-velocity setpoints right before the Land
    assert len(braked) >= 7, len(braked)  # more than BRAKED_S at 20 Hz
    assert all(np.array_equal(r, braked[0][0]) for r, _ in braked), braked
    assert k > 0  # the Tracker's last setpoint before them (its velocity is not zero)
    assert np.array_equal(braked[0][0], before[k - 1][0])  # held where the mission left it


# ---------------------------------------------------------------- outside control
async def test_an_outside_mode_change_is_obeyed_and_published(tmp_path: Path) -> None:
    """A ground station switches to Land mid-mission (`companion fly` as a process, a real
    broker): the companion stops streaming, commands nothing, says so, exits 4."""
    with mosquitto(tmp_path) as broker, own_sitl(44) as sitl, Heartbeats(sitl) as beats:
        async with listening(broker.port, "meta-tracking/v1/uav44/events") as seen:
            proc = companion_fly(sitl, tmp_path, "--method", "none", "--vehicle", "uav44",
                                 "--mqtt", f"127.0.0.1:{broker.port}")
            await asyncio.to_thread(until_mission, proc)
            await asyncio.sleep(0.8)
            ack = await asyncio.to_thread(gcs_command, sitl, mav.MAV_CMD_NAV_LAND)
            assert ack.result == mav.MAV_RESULT_ACCEPTED
            _, err = await asyncio.to_thread(proc.communicate, timeout=30)
            await asyncio.sleep(0.5)  # the last events reach the listener
        await asyncio.sleep(1.0)  # would a Hold from the companion have arrived by now?
    assert proc.returncode == 4, err
    assert "outside control: mode LAND: streaming stopped, nothing commanded" in err
    ended = [e for _, _, e in seen if e.get("event") == "ended"]
    assert len(ended) == 1, seen
    assert ended[0]["kind"] == "outside-control"
    assert ended[0]["exit_code"] == 4
    assert "outside control: mode LAND" in ended[0]["reason"]
    # not fought: from Land on, the vehicle only landed and disarmed (then PX4 shows Hold)
    landing = after(beats, lambda hb: hb[0] == FlightMode.AUTO_LAND)
    assert all(mode == FlightMode.AUTO_LAND or not armed for mode, armed in landing), landing


async def test_a_land_from_outside_during_the_take_off_is_obeyed_at_once(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A ground station switches to Land the moment the take-off request is answered (as PX4's
    failsafe did on a fresh PX4 SIH boot whose baro and compass failed: "Failsafe: blind land",
    disarmed 5 s later). The companion ends as outside control, exit 4, commanding nothing:
    before, it waited out 60 s for an altitude that never came and then commanded Land."""
    real = link_module.FCLink._request

    async def request(self: link_module.FCLink, what: str, call: Any,
                      timeout_s: float = 10.0) -> Any:
        out = await real(self, what, call, timeout_s)
        if what == "takeoff":  # the pilot's switch, as soon as the climb has begun
            ack = await asyncio.to_thread(gcs_command, sitl, mav.MAV_CMD_NAV_LAND)
            assert ack.result == mav.MAV_RESULT_ACCEPTED
        return out

    monkeypatch.setattr(link_module.FCLink, "_request", request)
    with own_sitl(16) as sitl, Heartbeats(sitl) as beats:
        with pytest.raises(FlightEnded) as ended:
            await fly(flight(sitl, tmp_path))
        await asyncio.sleep(1.0)  # would a Hold or Land from the companion have arrived by now?
    assert ended.value.kind == "outside-control", ended.value
    assert ended.value.exit_code == 4
    # what the HEARTBEATs showed from the second after the request on: still in Land, or
    # landed and disarmed already (a take-off of a few centimetres, at 3 times real time)
    assert re.fullmatch(r"outside control during the take-off: (mode LAND|disarmed)"
                        r"(, then disarmed)?: nothing commanded", str(ended.value)), ended.value
    landing = after(beats, lambda hb: hb[0] == FlightMode.AUTO_LAND)
    assert all(mode == FlightMode.AUTO_LAND or not armed for mode, armed in landing), landing


async def test_a_disarm_from_outside_stops_the_companion(tmp_path: Path) -> None:
    def disarm() -> None:
        gcs_command(sitl, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, FORCE)

    with own_sitl(45) as sitl, Heartbeats(sitl) as beats:
        with pytest.raises(FlightEnded) as ended:
            await fly(flight(sitl, tmp_path), progress=at_mission(0.8, disarm))
        await asyncio.sleep(1.0)  # would an arm or a mode command have arrived by now?
    assert ended.value.kind == "outside-control"
    assert ended.value.exit_code == 4
    assert str(ended.value) == "outside control: disarmed: streaming stopped, nothing commanded"
    flying = after(beats, lambda hb: hb == (FlightMode.OFFBOARD, True))
    disarmed = after(flying, lambda hb: not hb[1])
    assert not any(armed for _, armed in disarmed), disarmed  # not re-armed, not fought


async def test_a_hostile_setpoint_flood_off_the_path_ends_in_hold(tmp_path: Path) -> None:
    """Another client floods the offboard port with setpoints 3 m to the side: the vehicle is
    pulled off its path, and leaves the 1 m corridor; Hold, exit 5, never `mission done`."""
    stop = threading.Event()

    def flood() -> None:
        enc = mav.MAVLink(None, srcSystem=200, srcComponent=190)
        frame = bytes(mav.MAVLink_set_position_target_local_ned_message(
            0, sitl.system_id, 1, mav.MAV_FRAME_LOCAL_NED, 2552, 0.0, 3.0, -1.0,
            0, 0, 0, 0, 0, 0, 0, 0).pack(enc))
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            while not stop.is_set():
                for _ in range(20):
                    s.sendto(frame, ("127.0.0.1", sitl.offboard_port))
                time.sleep(0.005)

    def start_flood() -> None:
        threading.Thread(target=flood, daemon=True).start()

    try:
        with own_sitl(46) as sitl:
            with pytest.raises(FlightEnded) as ended:
                await fly(flight(sitl, tmp_path, corridor_m=1.0), progress=at_mission(0.8, start_flood))
            stop.set()
            mode, armed = sitl_mode(sitl)
    finally:
        stop.set()
    assert ended.value.kind == "corridor", ended.value
    assert ended.value.exit_code == 5
    assert "left the 1 m corridor about the path" in str(ended.value)
    # Hold, or Land where the flood swallowed the Hold requests (the CI once lost all four of
    # MAVSDK's tries): the supervisor retries while telemetry arrives (tests/test_safe_action.py)
    done = re.search(r": commanded (Hold|Land)", str(ended.value))
    assert done, ended.value
    shown = {"Hold": FlightMode.AUTO_LOITER, "Land": FlightMode.AUTO_LAND}[done.group(1)]
    assert (mode, armed) == (shown, True)


# ---------------------------------------------------------------- kill -9
def test_kill_9_of_the_companion_leaves_no_process_behind(tmp_path: Path) -> None:
    with own_sitl(47) as sitl:
        proc = companion_fly(sitl, tmp_path, "--method", "paper")
        until_mission(proc)
        below = descendants(proc.pid)
        kinds = {p: cmdline(p) for p in below}
        assert any("spawn_main" in c for c in kinds.values()), kinds  # the relearn worker
        assert any("resource_tracker" in c for c in kinds.values()), kinds
        proc.kill()
        proc.wait(timeout=10)
        deadline = time.monotonic() + 5.0
        while any(alive(p) for p in below) and time.monotonic() < deadline:
            time.sleep(0.1)
        left = {p: kinds[p] for p in below if alive(p)}
        # the autopilot's offboard-loss failsafe takes over after COM_OF_LOSS_T (1 wall s here)
        deadline = time.monotonic() + OFFBOARD_LOSS_WALL_S + 5.0
        mode, _ = sitl_mode(sitl)
        while mode == FlightMode.OFFBOARD and time.monotonic() < deadline:
            time.sleep(0.2)
            mode, _ = sitl_mode(sitl)
    assert left == {}, left
    assert mode != FlightMode.OFFBOARD
