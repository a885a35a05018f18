"""Three real QGroundControl plans (tests/data/plans, sources in tests/data/README.md) imported and
flown against `sitl run` over MAVLink, scaled down so that each flies in under a minute."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mav

from companion.flight.flightlog import read_log
from companion.flight.fly import FlightConfig, FlightError, fly
from companion.mission import Mission
from companion.missioncheck import check_mission, load_limits
from companion.plan import import_plan
from tests.mavclient import MavClient
from tests.support import sitl_process

pytestmark = pytest.mark.mavlink
PLANS = Path(__file__).resolve().parent / "data" / "plans"
SPEED = 2.0  # simulated s per wall s, as the other flights (tests/test_fly_e2e.py)
RETURN_ALT_M = 3.0  # RTL_RETURN_ALT for the scaled plans (PX4's 60 m default is for full size)

# (plan, horizontal scale, altitude scale, speed scale, SITL instance): the plans' legs are
# 70-230 m at 20-50 m and 5 m/s; scaled to legs of 1-10 m at 2-2.5 m and 1 m/s, the plan's
# shape and order kept. Instances 12-14: ports (14552+, 14592+, 18582+) no other test uses.
FLOWN = [
    ("mavsdk-qgroundcontrol_sample.plan", 1 / 20, 1 / 20, 1 / 5, 12),
    ("qgc-simple_square.plan", 1 / 40, 1 / 10, 1 / 5, 13),
    ("mavsdk-qgroundcontrol_sample_with_survey.plan", 1 / 10, 1 / 20, 1 / 5, 14),
]


def scaled(m: Mission, horizontal: float, vertical: float, speed: float) -> Mission:
    """The mission with north and east times `horizontal`, altitudes times `vertical`, speeds
    times `speed` (holds kept)."""
    def point(p: Any) -> list[float]:
        return [p[0] * horizontal, p[1] * horizontal, p[2] * vertical]

    data = m.model_dump()
    data["start"] = point(data["start"])
    data["takeoff_altitude_m"] *= vertical
    for seg in data["segments"]:
        if "to" in seg:
            seg["to"] = point(seg["to"])
            if seg["speed_m_s"] is not None:
                seg["speed_m_s"] *= speed
    data["name"] = f"{m.name}-scaled"
    return Mission.model_validate(data)


@pytest.mark.parametrize(("name", "horizontal", "vertical", "speed", "instance"), FLOWN,
                         ids=[f[0].removesuffix(".plan") for f in FLOWN])
async def test_a_real_qgc_plan_flies_on_the_sitl(name: str, horizontal: float, vertical: float,
                                                 speed: float, instance: int,
                                                 tmp_path: Path) -> None:
    """Imported (frames, skipped camera items, survey expanded, RTL), checked, and flown
    uncorrected: what is tested is the path the import makes, not the correction (with best,
    the survey's parallel passes once drew the correction off the path: see the note of
    issue 14, the Tracker's part)."""
    imported = import_plan(PLANS / name)
    mission = scaled(imported.mission, horizontal, vertical, speed)
    report = check_mission(mission, load_limits(), str)
    assert not report.errors, report.errors
    with sitl_process(speed=SPEED, instance=instance) as sitl:
        gcs = MavClient(sitl.gcs_port)
        try:
            gcs.mav.param_set_send(sitl.system_id, 1, b"RTL_RETURN_ALT", RETURN_ALT_M,
                                   mav.MAV_PARAM_TYPE_REAL32)
            gcs.recv("PARAM_VALUE", 5.0)
        finally:
            gcs.close()
        cfg = FlightConfig(url=sitl.mavsdk_url, mission=mission, method="none",
                           log_dir=tmp_path, vehicle="hummingbird", time_scale=SPEED)
        r = await fly(cfg)
    print(f"{name}: {len(mission.segments)} segments, {report.duration_s:.1f} s, end "
          f"{mission.end_action}: average deviation {r.avg_dev_cm:.2f} cm, max {r.max_dev_cm:.2f} cm")
    assert r.ended_by == "mission"
    assert r.steps >= report.duration_s / 0.05
    # the track flew through the plan's own waypoints, computed here from the JSON (not from
    # the Mission): a frame, sign or axis error puts them metres away at this scale; the bound
    # is half the 1.5 m corridor, above the cascade's lag at the corners (41 cm measured)
    _, cols = read_log(r.log)
    track = np.stack([cols["p_x"], cols["p_y"], cols["p_z"]], axis=1)
    misses = {where: float(np.linalg.norm(track - ned, axis=1).min())
              for where, ned in plan_waypoints(PLANS / name, horizontal, vertical)}
    print(f"{name}: the track's nearest pass to the plan's {len(misses)} waypoints: at most "
          f"{max(misses.values()) * 100:.1f} cm")
    for where, miss in misses.items():
        assert miss < 0.75, f"{where}: the track passes {miss:.2f} m from it"


def plan_waypoints(path: Path, horizontal: float, vertical: float) -> list[tuple[str, np.ndarray]]:
    """NAV_WAYPOINT positions of a frame-3 plan (surveys' generated items included), in scaled
    local NED metres about the plan's home (equirectangular, as QGC's own flat-earth maths)."""
    mission = json.loads(path.read_text())["mission"]
    lat0, lon0, _ = mission["plannedHomePosition"]
    out = []

    def visit(items: list[dict[str, Any]], prefix: str) -> None:
        for i, it in enumerate(items):
            if it["type"] == "ComplexItem":
                visit(it["TransectStyleComplexItem"]["Items"], f"{prefix}[{i}].Items")
            elif it["command"] == 16:
                assert it["frame"] == 3
                lat, lon, alt = it["params"][4:7]
                north = math.radians(lat - lat0) * 6_371_000.0
                east = math.radians(lon - lon0) * 6_371_000.0 * math.cos(math.radians(lat0))
                out.append((f"{prefix}[{i}]", np.array([north * horizontal, east * horizontal,
                                                        -alt * vertical])))

    visit(mission["items"], "items")
    return out


async def test_the_autopilots_own_fence_refuses_a_mission_before_arming(tmp_path: Path) -> None:
    """The offline check knows the SITL's default fence (500 m); a ground station set
    GF_MAX_HOR_DIST to 20 m: a mission 30 m out is refused after connecting, never armed."""
    mission = Mission.model_validate({"name": "out", "start": [0, 0, -2], "segments": [
        {"to": [30, 0, -2], "speed_m_s": 2.0}]})
    assert not check_mission(mission, load_limits(), str).errors  # fine for the defaults
    with sitl_process(speed=SPEED, instance=15) as sitl:
        gcs = MavClient(sitl.gcs_port)
        try:
            gcs.mav.param_set_send(sitl.system_id, 1, b"GF_MAX_HOR_DIST", 20.0,
                                   mav.MAV_PARAM_TYPE_REAL32)
            gcs.recv("PARAM_VALUE", 5.0)
            cfg = FlightConfig(url=sitl.mavsdk_url, mission=mission, method="none",
                               log_dir=tmp_path, time_scale=SPEED)
            with pytest.raises(FlightError, match=r"refusing to take off: the mission against the "
                               r"autopilot's geofence \(GF_MAX_HOR_DIST 20 m, GF_MAX_VER_DIST 120 m\)"
                               r": mission out: segments.0.to: the path reaches 30 m from home"):
                await fly(cfg)
            hb = gcs.recv("HEARTBEAT", 5.0, every=gcs.heartbeat)
        finally:
            gcs.close()
    assert not hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED  # it never armed
