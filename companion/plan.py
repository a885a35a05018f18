"""QGroundControl `.plan` files: their simple mission items as a Mission.

Takeoff (MAV_CMD_NAV_TAKEOFF, 22), waypoints (MAV_CMD_NAV_WAYPOINT, 16), land
(MAV_CMD_NAV_LAND, 21) and speed changes (MAV_CMD_DO_CHANGE_SPEED, 178) are read; other items
are refused by name. Global coordinates become local NED metres about the plan's home
position (flat earth: fine over a mission's few hundred metres).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from companion.bounded import BoundError, read_json
from companion.mission import Mission, load_mission
from companion.yamlfile import FileError
from sitl.yamlio import MAX_BYTES, MAX_DEPTH

NAV_WAYPOINT, NAV_LAND, NAV_TAKEOFF, DO_CHANGE_SPEED = 16, 21, 22, 178
EARTH_RADIUS_M = 6_371_000.0
DEFAULT_SPEED_M_S = 1.0


def _ned(lat: float, lon: float, alt: float, home: tuple[float, float, float]) -> list[float]:
    north = math.radians(lat - home[0]) * EARTH_RADIUS_M
    east = math.radians(lon - home[1]) * EARTH_RADIUS_M * math.cos(math.radians(home[0]))
    return [north, east, -alt]


def load_plan(path: str | Path) -> Mission:
    p = Path(path)
    try:  # bounded as the YAML missions are: size, nesting
        doc = read_json(p, max_bytes=MAX_BYTES, max_depth=MAX_DEPTH)
    except BoundError as exc:
        raise FileError(str(exc)) from None
    mission = doc.get("mission") if isinstance(doc, dict) else None
    if not isinstance(mission, dict) or doc.get("fileType") != "Plan":
        raise FileError(f"{p}: not a QGroundControl plan (fileType Plan with a mission)")
    home_raw = mission.get("plannedHomePosition")
    if not (isinstance(home_raw, list) and len(home_raw) == 3):
        raise FileError(f"{p}: mission.plannedHomePosition must be [lat, lon, alt]")
    home = (float(home_raw[0]), float(home_raw[1]), float(home_raw[2]))
    speed = float(mission.get("hoverSpeed") or mission.get("cruiseSpeed") or DEFAULT_SPEED_M_S)
    takeoff_alt, segments, end_action = None, [], "hold"
    for i, item in enumerate(mission.get("items") or []):
        where = f"{p}: mission.items[{i}]"
        if not isinstance(item, dict) or item.get("type") != "SimpleItem":
            raise FileError(f"{where}: only simple items are read (complex items such as surveys "
                            "are not)")
        cmd, params = item.get("command"), item.get("params")
        if not isinstance(params, list) or len(params) != 7:
            raise FileError(f"{where}: params must be a list of 7 numbers")
        if cmd == DO_CHANGE_SPEED:
            speed = float(params[1])
            continue
        if cmd not in (NAV_TAKEOFF, NAV_WAYPOINT, NAV_LAND):
            raise FileError(f"{where}: command {cmd} is not read (takeoff 22, waypoint 16, "
                            "land 21, change speed 178)")
        lat, lon, alt = (float(v) if v is not None else math.nan for v in params[4:7])
        if cmd == NAV_TAKEOFF:
            takeoff_alt = alt
            continue
        if cmd == NAV_LAND:
            end_action = "land"
            break
        if not all(math.isfinite(v) for v in (lat, lon, alt)):
            raise FileError(f"{where}: waypoint without latitude, longitude and altitude")
        segments.append({"to": _ned(lat, lon, alt, home), "speed_m_s": speed})
    if takeoff_alt is None:
        raise FileError(f"{p}: the plan has no takeoff item")
    if not segments:
        raise FileError(f"{p}: the plan has no waypoint")
    data: dict[str, Any] = {"name": p.stem, "frame": "ned", "takeoff_altitude_m": takeoff_alt,
                            "start": [0.0, 0.0, -takeoff_alt], "segments": segments,
                            "end_action": end_action,
                            "description": f"imported from {p.name}"}
    try:
        m = Mission.model_validate(data)
        m.trajectory()
    except (ValidationError, ValueError) as exc:
        raise FileError(f"{p}: the plan does not make a mission: {exc}") from None
    return m


def load_any(path: str | Path) -> Mission:
    """A mission from YAML or from a QGroundControl .plan, by extension."""
    return load_plan(path) if str(path).endswith(".plan") else load_mission(path)
