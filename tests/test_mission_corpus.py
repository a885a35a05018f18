"""Broken and dangerous missions and plans (tests/data/bad, tests/data/plans): each refused, or
accepted with a warning, naming the file and the line (YAML) or the item index (.plan)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from companion.cli import main
from companion.mission import Hold, Waypoint
from companion.missioncheck import load_checked
from companion.plan import import_plan
from companion.trajectory import peak_speed, through
from mtcommon.yamlio import FileError

DATA = Path(__file__).resolve().parent / "data"
BAD, PLANS = DATA / "bad", DATA / "plans"

# (file, refused?, what the message must say, with its location)
CORPUS = [
    ("underground-start.yaml", True, ":3: start: the start is 3.00 m below home"),
    ("underground-waypoint.yaml", True, ":6: segments.1.to: the path comes down to 0.50 m below home"),
    ("under-clearance.yaml", True, ":6: segments.0.to: the path comes down to 0.20 m above home, "
     "under the minimum clearance 0.5 m"),
    ("enu-underground.yaml", True, ":6: segments.0.to: the path comes down to 1.00 m below home"),
    ("far-away.yaml", True, ":5: segments.0.to: the path reaches 1000000 m from home, beyond 300 m"),
    ("too-fast-duration.yaml", True, ":6: segments.1.duration_s: the path's horizontal speed peaks "
     "at 149997.90 m/s"),
    ("too-fast-cruise.yaml", True, ":5: segments.0.speed_m_s: the path's horizontal speed peaks at "
     "12.00 m/s, over the hummingbird's 5.0 m/s"),
    ("climb-too-fast.yaml", True, ":5: segments.0.duration_s: the path's climb speed peaks at 9.37 m/s"),
    ("through-obstacle.yaml", True, ":5: segments.0.to: the path passes 0.10 m from obstacle 0's "
     "centre"),
    ("above-fence.yaml", True, ":5: segments.0.to: the path climbs to 150.0 m above home, over the "
     "fence ceiling (GF_MAX_VER_DIST 120.0 m"),
    ("takeoff-above-fence.yaml", True, ":3: takeoff_altitude_m: takeoff altitude 119.5 m is outside"),
    ("terrain-frame.plan", True, ": mission.items[2]: frame 10 (MAV_FRAME_GLOBAL_TERRAIN_ALT) is "
     "refused: a terrain-relative altitude needs a terrain model"),
    ("local-frame.plan", True, ": mission.items[2]: frame 1 is not read for a position"),
    ("amsl-underground.plan", True, ": mission.items[2]: the path comes down to 3.00 m below home"),
    ("far-away.plan", True, ": mission.items[2]: the path reaches 999999 m from home"),
    ("too-fast.plan", True, ": mission.items[3] (its cruise speed from mission.items[2]): the "
     "path's horizontal speed peaks at 15.00 m/s"),
    ("loiter-to-alt.plan", True, ": mission.items[2]: command 31 (MAV_CMD_NAV_LOITER_TO_ALT) is "
     "not read"),
    ("do-jump.plan", True, ": mission.items[3]: command 177 (MAV_CMD_DO_JUMP) is not read: it "
     "changes the path"),
    ("camera-and-gimbal.plan", False, ": mission.items[3]: command 205 (MAV_CMD_DO_MOUNT_CONTROL) "
     "skipped"),
    # real plans written by QGroundControl (tests/data/README.md)
    ("../plans/mavsdk-qgroundcontrol_sample_with_structured_scan.plan", True,
     ": mission.items[1]: complex item 'StructureScan' is not read"),
    ("../plans/mavsdk-qgroundcontrol_sample_with_survey_missing_items.plan", True,
     ": mission.items[1]: complex item 'survey' has no generated items"),
    ("../plans/qgc-PX4SITL-PX4-MultiRotor.plan", True,
     ": mission.items[5]: altitude (params[6]) None is not a number"),
    ("../plans/mavsdk-qgroundcontrol_sample_with_survey.plan", True,
     ": mission.items[1].TransectStyleComplexItem.Items[5] (its cruise speed from "
     "mission.hoverSpeed): the path's horizontal acceleration peaks at 3.75 m/s^2"),
    ("../plans/mavsdk-qgroundcontrol_sample.plan", False,
     ": mission.items[2]: command 2000 (MAV_CMD_IMAGE_START_CAPTURE) skipped"),
]


@pytest.mark.parametrize(("name", "refused", "message"), CORPUS, ids=[c[0] for c in CORPUS])
def test_each_bad_mission_is_refused_or_warned_by_file_and_line_or_item(
        name: str, refused: bool, message: str, capsys: pytest.CaptureFixture[str]) -> None:
    """`companion mission check` on the file: exit 2 with the located reason, or 0 and a warning."""
    path = BAD / name
    code = main(["mission", "check", str(path)])
    err = capsys.readouterr().err
    assert code == (2 if refused else 0), err
    assert f"{path}{message}" in err
    assert "pydantic" not in err  # never the library's text or its errors.pydantic.dev links


def test_strict_refuses_what_is_otherwise_skipped(capsys: pytest.CaptureFixture[str]) -> None:
    """--strict: the first camera item refuses the plan, by index."""
    path = BAD / "camera-and-gimbal.plan"
    assert main(["mission", "check", "--strict", str(path)]) == 2
    err = capsys.readouterr().err
    assert f"{path}: mission.items[1]: command 530 (MAV_CMD_SET_CAMERA_MODE) is not read " \
           "(refused under --strict)" in err


def test_fly_refuses_a_bad_mission_before_connecting(capsys: pytest.CaptureFixture[str]) -> None:
    """`companion fly` checks the mission first: the underground start never reaches MAVSDK."""
    path = BAD / "underground-start.yaml"
    assert main(["fly", str(path), "--url", "udpin://0.0.0.0:14599"]) == 2
    assert f"{path}:3: start: the start is 3.00 m below home" in capsys.readouterr().err


def test_amsl_altitudes_have_home_subtracted(tmp_path: Path) -> None:
    """Frame 0 (AMSL): home at 88 m and a waypoint at 103 m is 15 m above home (issue 14)."""
    home = [47.0, 8.0, 88.0]
    items = [{"type": "SimpleItem", "command": 22, "frame": 0, "params": [0, 0, 0, None, 47.0, 8.0, 93.0]},
             {"type": "SimpleItem", "command": 16, "frame": 0,
              "params": [0, 0, 0, None, 47.0001, 8.0, 103.0]},
             {"type": "SimpleItem", "command": 16, "frame": 3,
              "params": [2.0, 0, 0, None, 47.0001, 8.0001, 15.0]},
             {"type": "SimpleItem", "command": 20, "frame": 2, "params": [0] * 7}]
    f = tmp_path / "amsl.plan"
    f.write_text(json.dumps({"fileType": "Plan", "mission": {"plannedHomePosition": home,
                                                            "hoverSpeed": 2, "items": items}}))
    m = import_plan(f).mission
    assert m.takeoff_altitude_m == pytest.approx(5.0)
    first, second, third = m.segments
    assert isinstance(first, Waypoint)
    assert isinstance(second, Waypoint)
    assert first.to[2] == pytest.approx(-15.0)  # 103 m AMSL - 88 m home
    assert second.to[2] == pytest.approx(-15.0)  # frame 3: already above home
    assert isinstance(third, Hold)
    assert third.hold_s == 2.0  # the waypoint's param 1, its hold time
    assert m.end_action == "return"  # MAV_CMD_NAV_RETURN_TO_LAUNCH


def test_a_survey_is_expanded_to_the_waypoints_qgc_generated() -> None:
    """The MAVSDK sample survey: its 8 generated waypoints, the camera items among them skipped."""
    imported = import_plan(PLANS / "mavsdk-qgroundcontrol_sample_with_survey.plan")
    assert len(imported.mission.segments) == 8
    assert imported.item_of_segment[0] == "mission.items[1].TransectStyleComplexItem.Items[0]"
    skipped = [w for w in imported.warnings if "MAV_CMD_DO_SET_CAM_TRIGG_DIST" in w]
    assert len(skipped) == 4
    assert any("no takeoff item: taking off to 50.0 m" in w for w in imported.warnings)


@pytest.mark.parametrize("speed", [0.5, 1.0, 5.0])
def test_a_cruise_speed_is_the_peak_of_the_leg(speed: float) -> None:
    """speed_m_s is PX4's cruise speed: the min-jerk path reaches it and never exceeds it, on a
    rest-to-rest leg and on a chain with corners (before: the average, a 5 m/s plan peaked 8.6)."""
    for pts in ([[0, 0, -2], [10, 0, -2]], [[0, 0, -2], [10, 0, -2], [10, 8, -4], [0, 9, -2]]):
        tr = through(pts, cruise=speed)
        _, v, _ = tr.sample(np.linspace(0.0, tr.duration, 200_001))
        top = float(np.linalg.norm(v, axis=1).max())
        assert top <= speed * (1 + 1e-9)
        assert top >= speed * (1 - 1e-4)  # and it is reached: the legs are not slower than asked
        exact = max(peak_speed(tr.coeffs[i], float(tr.knots[i + 1] - tr.knots[i]))
                    for i in range(len(tr.coeffs)))
        assert exact == pytest.approx(top, rel=1e-6)  # the root-finding peak is the sampled one


def test_mission_check_reports_the_average_and_the_peak(capsys: pytest.CaptureFixture[str]) -> None:
    """On the shipped square (1 m/s cruise, 4 m legs): average 0.53 m/s, peak 1.00 m/s."""
    square = Path(__file__).resolve().parents[1] / "missions" / "square.yaml"
    assert main(["mission", "check", str(square)]) == 0
    out = capsys.readouterr().out
    assert "segment 0: 4.00 m in 7.50 s, average 0.53 m/s, peak 1.00 m/s" in out
    assert "segment 1: hold 0.5 s" in out


def test_an_unknown_airframe_is_named() -> None:
    with pytest.raises(FileError, match="no mission limits for vehicle 'tiny'"):
        load_checked(Path(__file__).resolve().parents[1] / "missions" / "square.yaml", vehicle="tiny")
