"""The companion against `sitl run` as a subprocess over UDP loopback, and its refusals."""

from __future__ import annotations

import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

from companion.flight.flightlog import read_log
from companion.flight.fly import FlightConfig, fly
from companion.mission import load_mission
from tests.support import sitl_process

pytestmark = pytest.mark.mavlink
ROOT = Path(__file__).resolve().parents[1]
F1STAR = str(ROOT / "params" / "scenarios" / "f1star.yaml")
SPEED = 3.0


async def test_the_paper_mission_under_f1star_uncorrected_and_with_best(tmp_path: Path) -> None:
    mission = load_mission(ROOT / "missions" / "paper-slalom.yaml")
    with sitl_process("--scenario", F1STAR, speed=SPEED) as sitl:
        results = {}
        for method in ("none", "best"):
            cfg = FlightConfig(url=sitl.mavsdk_url, mission=mission, method=method,
                               fc_profile="px4", log_dir=tmp_path, vehicle="hummingbird",
                               fault="F1star", time_scale=SPEED)
            results[method] = await fly(cfg)
    none, best = results["none"], results["best"]
    assert best.log.name == "hummingbird_paper-slalom_best_F1star.csv"
    meta, cols = read_log(best.log)
    assert meta["method"] == "best"
    assert len(cols["t"]) == best.steps >= 200
    # the evaluator's batch figures for F1* on px4: baseline 22.7 cm, best 1.6 cm
    assert none.avg_dev_cm > 12.0
    assert best.avg_dev_cm < none.avg_dev_cm / 4
    assert best.avg_dev_cm < 4.0


def companion(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "companion", *args], capture_output=True,
                          text=True, timeout=timeout, check=False)


def test_a_missing_model_refuses_to_take_off(tmp_path: Path) -> None:
    start = time.monotonic()
    res = companion("fly", str(ROOT / "missions" / "paper-slalom.yaml"), "--model",
                    str(tmp_path / "nowhere"), "--url", "udpin://0.0.0.0:14599")
    assert res.returncode == 2
    assert "refusing to take off" in res.stderr
    assert "missing model.json" in res.stderr
    assert time.monotonic() - start < 30  # it never waited for an autopilot


def test_an_invalid_mission_is_refused_before_connecting(tmp_path: Path) -> None:
    bad = tmp_path / "m.yaml"
    bad.write_text("name: m\nstart: [0, 0, -1]\nsegments:\n  - {to: [1, 0, -1]}\n")
    res = companion("fly", str(bad), "--url", "udpin://0.0.0.0:14599")
    assert res.returncode == 2
    assert f"{bad}:4: segments.0: give exactly one of speed_m_s or duration_s" in res.stderr


def test_a_dead_flight_controller_is_detected_within_2_s() -> None:
    with sitl_process("--scenario", F1STAR, speed=SPEED, check_exit=False) as sitl:
        proc = subprocess.Popen(
            [sys.executable, "-m", "companion", "fly", str(ROOT / "missions" / "paper-slalom.yaml"),
             "--url", sitl.mavsdk_url, "--time-scale", str(SPEED), "--log", "/tmp/companion-e2e"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        assert proc.stdout is not None
        for line in proc.stdout:
            if "flying paper-slalom" in line:
                break
        time.sleep(1.0)
        sitl.proc.kill()  # the autopilot dies mid-mission
        killed = time.monotonic()
        _, err = proc.communicate(timeout=30)
        detected = time.monotonic() - killed
        sitl.proc.wait()
    assert proc.returncode == 2
    match = re.search(r"lost the flight controller: no telemetry for ([0-9.]+) s", err)
    assert match, err
    print(f"silent {match.group(1)} s when detected; exited {detected:.2f} s after the kill")
    assert float(match.group(1)) < 2.0  # the 1.5 s link timeout, checked every 0.1 s
    assert detected < 4.0  # then the flight log is closed and MAVSDK torn down
