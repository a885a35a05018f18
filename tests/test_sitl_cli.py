"""`sitl run` as users run it: clean exits, clear errors, lockstep time, telemetry logs."""

from __future__ import annotations

import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mav

from tests.mavclient import MavClient
from tests.support import sitl_process

pytestmark = pytest.mark.mavlink


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "sitl", *args], capture_output=True, text=True,
                          timeout=120, check=False)


@pytest.mark.parametrize(("args", "message"), [
    (["run", "--fault", "thrust_loss:rotor=7,efficiency=0.5"], "rotor must be 1..4"),
    (["run", "--fault", "nonsense"], "unknown fault kind 'nonsense'"),
    (["run", "--airframe", "concorde"], "no vehicle named 'concorde'"),
    (["run", "--fc", "lqr"], "no fc named 'lqr'"),
    (["run", "--speed", "0"], "speed must lie in"),
    (["run", "--instance", "300"], "instance must lie in 0..253"),
    (["run", "--scenario", "/nonexistent.yaml"], "cannot read"),
    (["run", "--offboard-remote", "nohost"], "expected HOST:PORT"),
])
def test_bad_arguments_exit_2_with_the_reason(args: list[str], message: str) -> None:
    result = _run(*args)
    assert result.returncode == 2
    assert message in result.stderr


def test_sigint_and_sigterm_exit_0_and_a_busy_port_is_named() -> None:
    with sitl_process() as sitl:  # the context manager stops it with SIGTERM and checks 0
        clash = _run("run", "--instance", str(sitl.instance))
        assert clash.returncode == 2
        assert f"UDP 0.0.0.0:{14580 + sitl.instance}" in clash.stderr
    with sitl_process() as sitl:
        assert sitl.terminate(signal.SIGINT) == 0
        assert "sitl: stopped" in "\n".join(sitl.output)


def test_params_command_lists_px4_names() -> None:
    result = _run("params")
    assert result.returncode == 0
    assert "COM_OF_LOSS_T" in result.stdout
    assert "SIM_THR_EFF4" in result.stdout


def test_speed_factor_runs_simulated_time_fast_with_wall_clock_heartbeats() -> None:
    """At --speed 8: time_boot_ms advances several times (at most 8x) as fast as the wall
    clock; heartbeats stay 1 per second."""
    with sitl_process(speed=8.0) as sitl:
        c = MavClient.offboard(sitl)
        try:
            c.heartbeat()
            first = c.recv("HEARTBEAT", 10.0, lambda m: m.get_srcSystem() == sitl.system_id)
            t0 = time.monotonic()
            boot0 = c.recv("LOCAL_POSITION_NED", 2.0).time_boot_ms
            beats = 0
            while time.monotonic() - t0 < 4.0:
                c.recv("HEARTBEAT", 3.0, lambda m: m.get_srcSystem() == sitl.system_id)
                beats += 1
            wall = time.monotonic() - t0
            boot1 = c.recv("LOCAL_POSITION_NED", 2.0).time_boot_ms
            ratio = (boot1 - boot0) / 1000.0 / wall
            # paced to at most 8x; below it on a loaded machine (6.0 in one CI run beside an
            # evaluation): what is checked is that the factor is applied, not how fast it runs
            assert 3.0 < ratio < 9.0, f"simulated/wall time ratio {ratio:.2f}"
            assert 3 <= beats <= 5, f"{beats} heartbeats in {wall:.1f} s"
            assert first.type == mav.MAV_TYPE_QUADROTOR
        finally:
            c.close()


def _mavloss(path: Path) -> tuple[int, int, float]:
    """pymavlink's mavloss tool on a tlog, as a user runs it: (packets, lost, loss %)."""
    tool = Path(sys.executable).with_name("mavloss.py")
    out = subprocess.run([sys.executable, str(tool), "--dialect", "common", str(path)],
                         capture_output=True, text=True, timeout=120, check=True).stdout
    match = re.search(r"(\d+) packets, (\d+) lost ([\d.]+)%", out)
    assert match is not None, out
    return int(match[1]), int(match[2]), float(match[3])


def _exchange(c: MavClient, sysid: int) -> None:
    """A ground station's first seconds: a heartbeat, the autopilot's, one command."""
    c.heartbeat()
    c.recv("HEARTBEAT", 10.0, lambda m: m.get_srcSystem() == sysid)
    c.command(sysid, 31001)
    c.recv("SYS_STATUS", 5.0)
    time.sleep(0.5)


@pytest.mark.parametrize("link", ["gcs", "offboard"])
def test_tlog_records_one_link_that_mavloss_reads_as_lossless(tmp_path: Path, link: str) -> None:
    """--tlog records one link (the GCS link by default), packets in and out, stamped, and
    pymavlink's mavloss finds no sequence gap in it."""
    path = tmp_path / "flight.tlog"
    args = ("--tlog", str(path)) if link == "gcs" else ("--tlog", str(path), "--tlog-link", link)
    with sitl_process(*args, speed=2.0) as sitl:
        c = MavClient(sitl.gcs_port) if link == "gcs" else MavClient.offboard(sitl)
        try:
            _exchange(c, sitl.system_id)
        finally:
            c.close()
    log = mavutil.mavlink_connection(str(path))
    kinds: dict[str, int] = {}
    stamps = []
    sources = set()
    while (m := log.recv_match()) is not None:
        kinds[m.get_type()] = kinds.get(m.get_type(), 0) + 1
        stamps.append(m._timestamp)
        sources.add((m.get_srcSystem(), m.get_srcComponent()))
    assert kinds.get("HEARTBEAT", 0) >= 2  # ours out, the client's in
    assert kinds.get("COMMAND_LONG") == 1  # once: one link, not both
    assert kinds.get("COMMAND_ACK") == 1
    assert kinds.get("SYS_STATUS", 0) >= 1
    assert sources == {(sitl.system_id, 1), (255, 190)}
    assert stamps == sorted(stamps)
    assert abs(stamps[-1] - time.time()) < 60
    packets, lost, percent = _mavloss(path)
    assert packets == sum(kinds.values())
    assert (lost, percent) == (0, 0.0)


def test_instances_run_side_by_side_with_their_own_ids_and_ports() -> None:
    with sitl_process() as a, sitl_process("--fc", "pd") as b:
        assert a.instance != b.instance
        for sitl in (a, b):
            c = MavClient.offboard(sitl)
            try:
                c.heartbeat()
                hb = c.recv("HEARTBEAT", 10.0)
                assert hb.get_srcSystem() == sitl.system_id  # only its own vehicle on its port
                c.mav.param_request_read_send(sitl.system_id, 1, b"MAV_SYS_ID", -1)
                assert c.recv("PARAM_VALUE", 3.0).get_srcSystem() == sitl.system_id
            finally:
                c.close()
