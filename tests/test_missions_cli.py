"""Mission files from the command line: check, schema, plot, and QGroundControl .plan import."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from companion.mission import Waypoint
from companion.plan import load_plan

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ["paper-slalom", "line-0.5", "square", "figure-8"]
PLAN = {
    "fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
    "mission": {"version": 2, "firmwareType": 12, "vehicleType": 2, "cruiseSpeed": 15,
                "hoverSpeed": 1.5, "plannedHomePosition": [47.397742, 8.545594, 488.0],
                "items": [
                    {"type": "SimpleItem", "command": 22, "frame": 3,
                     "params": [0, 0, 0, None, 47.397742, 8.545594, 3.0]},
                    {"type": "SimpleItem", "command": 16, "frame": 3,
                     "params": [0, 0, 0, None, 47.397787, 8.545594, 3.0]},
                    {"type": "SimpleItem", "command": 178, "frame": 2, "params": [1, 0.5, -1, 0, 0, 0, 0]},
                    {"type": "SimpleItem", "command": 16, "frame": 3,
                     "params": [0, 0, 0, None, 47.397787, 8.545660, 4.0]},
                    {"type": "SimpleItem", "command": 21, "frame": 3,
                     "params": [0, 0, 0, None, 47.397787, 8.545660, 0.0]}]},
}


def companion(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "companion", *args], capture_output=True,
                          text=True, timeout=120, check=False)


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_missions_check(name: str) -> None:
    res = companion("mission", "check", str(ROOT / "missions" / f"{name}.yaml"))
    assert res.returncode == 0, res.stderr
    assert "is valid" in res.stdout


def test_an_invalid_mission_names_file_line_and_key(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\nstart: [0, 0, -1]\nsegments:\n  - {to: [1, 0, -1], speed_m_s: -2}\n")
    res = companion("mission", "check", str(bad))
    assert res.returncode == 2
    assert f"{bad}:4: segments.0.speed_m_s" in res.stderr


def test_schema_is_json_schema_for_editors() -> None:
    res = companion("mission", "schema")
    schema = json.loads(res.stdout)
    assert {"name", "start", "segments"} <= set(schema["required"])
    assert "end_action" in schema["properties"]


def test_plot_writes_a_figure(tmp_path: Path) -> None:
    out = tmp_path / "f8.png"
    res = companion("mission", "plot", str(ROOT / "missions" / "figure-8.yaml"), "--out", str(out))
    assert res.returncode == 0, res.stderr
    assert out.stat().st_size > 10_000


def test_plan_import_takeoff_waypoints_speed_and_land(tmp_path: Path) -> None:
    f = tmp_path / "survey.plan"
    f.write_text(json.dumps(PLAN))
    m = load_plan(f)
    assert m.takeoff_altitude_m == 3.0
    assert m.end_action == "land"
    assert m.start == (0.0, 0.0, -3.0)
    first, second = m.segments
    assert isinstance(first, Waypoint)
    assert isinstance(second, Waypoint)
    # 0.000045 deg of latitude is 5.0 m north; 0.000066 deg of longitude at 47.4 deg is 4.96 m east
    assert np.allclose(first.to, (5.004, 0.0, -3.0), atol=0.01)
    assert np.allclose(second.to, (5.004, 4.96, -4.0), atol=0.01)
    assert first.speed_m_s == 1.5  # the plan's hover speed
    assert second.speed_m_s == 0.5  # after DO_CHANGE_SPEED
    res = companion("mission", "check", str(f))
    assert res.returncode == 0, res.stderr


def test_plan_with_unsupported_items_is_refused(tmp_path: Path) -> None:
    doc = json.loads(json.dumps(PLAN))
    doc["mission"]["items"].insert(1, {"type": "SimpleItem", "command": 31, "frame": 3,
                                       "params": [0, 0, 0, 0, 47.3, 8.5, 3.0]})
    f = tmp_path / "loiter.plan"
    f.write_text(json.dumps(doc))
    res = companion("mission", "check", str(f))
    assert res.returncode == 2
    assert "mission.items[1]: command 31 (MAV_CMD_NAV_LOITER_TO_ALT) is not read" in res.stderr
