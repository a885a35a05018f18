"""QGroundControl `.plan` files as a Mission, read the way PX4 flies them.

Read: takeoff (MAV_CMD_NAV_TAKEOFF, 22), waypoints (16, with their hold time), loiter-time (19,
a hold at a position), land (21) and return to launch (20) as the end, speed changes
(DO_CHANGE_SPEED, 178: PX4's cruise speed), and survey and corridor-scan complex items through
the waypoints QGC generated for them (`TransectStyleComplexItem.Items`). Items that do not move
the vehicle (camera, gimbal, ROI, other DO_* commands) are skipped with a warning naming each
by its index (refused under `strict`); anything that changes the path in a way not modelled
here is refused by name. Altitudes: frame 3 (GLOBAL_RELATIVE_ALT) is above home, frame 0
(GLOBAL, AMSL) has the plan's home altitude subtracted, frame 10 (GLOBAL_TERRAIN_ALT) is
refused: it needs a terrain model. Latitude and longitude become local NED metres about the
plan's home (flat earth: fine over a mission's few hundred metres).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from companion.bounded import BoundError, read_json
from companion.mission import Mission
from mtcommon.yamlio import MAX_BYTES, MAX_DEPTH, FileError, first_error

NAV_WAYPOINT, NAV_RETURN_TO_LAUNCH, NAV_LAND, NAV_TAKEOFF = 16, 20, 21, 22
NAV_LOITER_TIME = 19
DO_CHANGE_SPEED = 178
EARTH_RADIUS_M = 6_371_000.0
DEFAULT_SPEED_M_S = 1.0
# PX4 MIS_TAKEOFF_ALT's default (m above home): the take-off PX4 inserts when a plan has none
MIS_TAKEOFF_ALT_M = 2.5

# Frames with a meaning for altitude: MAV_FRAME_GLOBAL(_INT) is AMSL, *_RELATIVE_ALT(_INT) is
# above home; *_TERRAIN_ALT(_INT) would need the terrain under every waypoint.
AMSL_FRAMES = {0: "MAV_FRAME_GLOBAL", 5: "MAV_FRAME_GLOBAL_INT"}
RELATIVE_FRAMES = {3: "MAV_FRAME_GLOBAL_RELATIVE_ALT", 6: "MAV_FRAME_GLOBAL_RELATIVE_ALT_INT"}
TERRAIN_FRAMES = {10: "MAV_FRAME_GLOBAL_TERRAIN_ALT", 11: "MAV_FRAME_GLOBAL_TERRAIN_ALT_INT"}

# Items that do not move the vehicle: skipped (with a warning) as the path is concerned.
SKIPPED = {
    200: "MAV_CMD_DO_CONTROL_VIDEO", 201: "MAV_CMD_DO_SET_ROI",
    202: "MAV_CMD_DO_DIGICAM_CONFIGURE", 203: "MAV_CMD_DO_DIGICAM_CONTROL",
    204: "MAV_CMD_DO_MOUNT_CONFIGURE", 205: "MAV_CMD_DO_MOUNT_CONTROL",
    206: "MAV_CMD_DO_SET_CAM_TRIGG_DIST", 214: "MAV_CMD_DO_SET_CAM_TRIGG_INTERVAL",
    195: "MAV_CMD_DO_SET_ROI_LOCATION", 196: "MAV_CMD_DO_SET_ROI_WPNEXT_OFFSET",
    197: "MAV_CMD_DO_SET_ROI_NONE", 189: "MAV_CMD_DO_LAND_START",
    530: "MAV_CMD_SET_CAMERA_MODE", 531: "MAV_CMD_SET_CAMERA_ZOOM", 532: "MAV_CMD_SET_CAMERA_FOCUS",
    1000: "MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW", 1001: "MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE",
    2000: "MAV_CMD_IMAGE_START_CAPTURE", 2001: "MAV_CMD_IMAGE_STOP_CAPTURE",
    2003: "MAV_CMD_DO_TRIGGER_CONTROL", 2500: "MAV_CMD_VIDEO_START_CAPTURE",
    2501: "MAV_CMD_VIDEO_STOP_CAPTURE",
}
# DO_* commands that change where or when the vehicle flies: refused, never skipped.
PATH_CHANGING_DO = {177: "MAV_CMD_DO_JUMP", 179: "MAV_CMD_DO_SET_HOME",
                    192: "MAV_CMD_DO_REPOSITION", 193: "MAV_CMD_DO_PAUSE_CONTINUE"}
DO_RANGE = range(176, 260)  # MAV_CMD_DO_*: actions, not navigation
TRANSECT_ITEMS = ("survey", "CorridorScan")  # complex items whose waypoints QGC stores


def command_name(cmd: object) -> str:
    """MAVLink's name for a MAV_CMD number (pymavlink's table, the protocol's definition)."""
    from pymavlink.dialects.v20 import common as mav  # noqa: PLC0415 (0.4 s; only for errors)

    entry = mav.enums["MAV_CMD"].get(cmd) if isinstance(cmd, int) else None
    return f"command {cmd} ({entry.name})" if entry is not None else f"command {cmd}"


@dataclass
class PlanImport:
    """A plan read as a Mission, where each of its parts came from, and what was skipped."""

    mission: Mission
    path: Path
    item_of_segment: list[str]  # "mission.items[4]" for segments[i]
    speed_source: list[str]  # the item (or mission.hoverSpeed) that set segments[i]'s speed
    takeoff_item: str
    warnings: list[str] = field(default_factory=list)

    def locate(self, keys: Sequence[str | int]) -> str:
        """`file: mission.items[i]` for a key path into the Mission (the check's errors)."""
        where = "mission"
        if keys and keys[0] == "segments" and len(keys) > 1 and isinstance(keys[1], int):
            i = keys[1]
            where = self.item_of_segment[i]
            if len(keys) > 2 and keys[2] == "speed_m_s":
                where += f" (its cruise speed from {self.speed_source[i]})"
        elif keys and keys[0] in ("start", "takeoff_altitude_m"):
            where = self.takeoff_item
        return f"{self.path}: {where}"


@dataclass
class _Reader:
    """The state of a walk through a plan's items, in order."""

    path: Path
    home: tuple[float, float, float]
    strict: bool
    speed: float
    speed_source: str = "mission.hoverSpeed"
    takeoff_alt: float | None = None
    takeoff_item: str = "mission.items (no takeoff item)"
    end_action: str = "hold"
    segments: list[dict[str, Any]] = field(default_factory=list)
    item_of_segment: list[str] = field(default_factory=list)
    speed_of_segment: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    def fail(self, where: str, msg: str) -> FileError:
        return FileError(f"{self.path}: {where}: {msg}")

    def skip(self, where: str, what: str) -> None:
        if self.strict:
            raise self.fail(where, f"{what} is not read (refused under --strict)")
        self.warnings.append(f"{self.path}: {where}: {what} skipped: it does not move the vehicle")

    def above_home(self, where: str, frame: Any, alt: Any) -> float:
        """An item's altitude in m above home, by its frame."""
        if frame in TERRAIN_FRAMES:
            raise self.fail(where, f"frame {frame} ({TERRAIN_FRAMES[frame]}) is refused: "
                            "a terrain-relative altitude needs a terrain model, which the "
                            "companion does not have (use frame 3, above home, or 0, AMSL)")
        if frame not in AMSL_FRAMES and frame not in RELATIVE_FRAMES:
            raise self.fail(where, f"frame {frame} is not read for a position (0 "
                            f"{AMSL_FRAMES[0]}, AMSL; 3 {RELATIVE_FRAMES[3]}, above home)")
        if not (isinstance(alt, int | float) and math.isfinite(alt)):
            raise self.fail(where, f"altitude (params[6]) {alt} is not a number")
        return float(alt) - self.home[2] if frame in AMSL_FRAMES else float(alt)

    def north_east(self, where: str, lat: Any, lon: Any) -> list[float]:
        if not all(isinstance(v, int | float) and math.isfinite(v) for v in (lat, lon)):
            raise self.fail(where, "a position needs a latitude and a longitude (params[4:6])")
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            raise self.fail(where, f"latitude {lat} or longitude {lon} out of range")
        north = math.radians(lat - self.home[0]) * EARTH_RADIUS_M
        east = math.radians(lon - self.home[1]) * EARTH_RADIUS_M * math.cos(math.radians(self.home[0]))
        return [north, east]

    def ned(self, where: str, frame: Any, lat: Any, lon: Any, alt: Any) -> list[float]:
        """Local NED (m) about home; z is minus the altitude above home."""
        up = self.above_home(where, frame, alt)
        return [*self.north_east(where, lat, lon), -up]

    def add(self, where: str, seg: dict[str, Any]) -> None:
        self.segments.append(seg)
        self.item_of_segment.append(where)
        self.speed_of_segment.append(self.speed_source if "speed_m_s" in seg else where)

    def item(self, where: str, item: Any) -> bool:
        """Read one item; False once the mission has ended (land or return)."""
        if not isinstance(item, dict):
            raise self.fail(where, "an item is an object")
        kind = item.get("type")
        if kind == "ComplexItem":
            return self.complex(where, item)
        if kind != "SimpleItem":
            raise self.fail(where, f"item type {kind!r} is not read (SimpleItem, ComplexItem)")
        cmd, params, frame = item.get("command"), item.get("params"), item.get("frame")
        if not isinstance(params, list) or len(params) != 7:
            raise self.fail(where, "params must be a list of 7 numbers")
        if cmd == DO_CHANGE_SPEED:
            self.change_speed(where, params)
        elif cmd == NAV_TAKEOFF:
            if self.segments:
                raise self.fail(where, "a takeoff after waypoints is not read")
            # PX4 climbs where the vehicle stands: only the altitude counts
            self.takeoff_alt = self.above_home(where, frame, params[6])
            self.takeoff_item = where
        elif cmd in (NAV_WAYPOINT, NAV_LOITER_TIME):
            to = self.ned(where, frame, *params[4:7])
            self.add(where, {"to": to, "speed_m_s": self.speed})
            hold_s = params[0] if isinstance(params[0], int | float) else 0.0
            if hold_s > 0:  # param 1: hold time (s), for a waypoint and a loiter-time alike
                self.add(where, {"hold_s": float(hold_s)})
        elif cmd in (NAV_LAND, NAV_RETURN_TO_LAUNCH):
            self.end(where, cmd, params)
            return False
        elif cmd in SKIPPED:
            self.skip(where, command_name(cmd))
        elif cmd in PATH_CHANGING_DO or not (isinstance(cmd, int) and cmd in DO_RANGE):
            raise self.fail(where, f"{command_name(cmd)} is not read: it changes the path in a way "
                            "this import does not model (takeoff 22, waypoint 16, loiter time 19, "
                            "land 21, return 20, change speed 178 are read)")
        else:
            self.skip(where, command_name(cmd))
        return True

    def change_speed(self, where: str, params: list[Any]) -> None:
        kind, speed = params[0], params[1]
        if kind in (2, 3):  # climb / descent speed: PX4's MPC_Z_V_AUTO_*, not modelled here
            self.skip(where, f"{command_name(DO_CHANGE_SPEED)} of the climb or descent speed")
        elif not isinstance(speed, int | float) or speed <= 0:  # -1: "no change" in MAVLink
            self.skip(where, f"{command_name(DO_CHANGE_SPEED)} without a speed ({speed})")
        else:
            self.speed, self.speed_source = float(speed), where

    def end(self, where: str, cmd: int, params: list[Any]) -> None:
        if cmd == NAV_RETURN_TO_LAUNCH:
            self.end_action = "return"
            return
        self.end_action = "land"
        lat, lon = params[4], params[5]
        if not (isinstance(lat, int | float) and isinstance(lon, int | float)) or not self.segments:
            return  # land where the vehicle is, as PX4 does without a position
        last = next(s["to"] for s in reversed(self.segments) if "to" in s)
        spot = self.north_east(where, lat, lon)
        if math.dist(spot[:2], last[:2]) > 0.5:  # PX4 flies to the land position, then descends
            self.add(where, {"to": [spot[0], spot[1], last[2]], "speed_m_s": self.speed})

    def complex(self, where: str, item: dict[str, Any]) -> bool:
        name = item.get("complexItemType")
        if name not in TRANSECT_ITEMS:
            raise self.fail(where, f"complex item {name!r} is not read: QGC stores no waypoints "
                            f"for it (read: {', '.join(TRANSECT_ITEMS)}, expanded to their "
                            "generated waypoints)")
        transect = item.get("TransectStyleComplexItem")
        inner = transect.get("Items") if isinstance(transect, dict) else None
        if not isinstance(inner, list) or not inner:
            raise self.fail(where, f"complex item {name!r} has no generated items "
                            "(TransectStyleComplexItem.Items): open and save it in QGroundControl")
        for j, sub in enumerate(inner):
            if not self.item(f"{where}.TransectStyleComplexItem.Items[{j}]", sub):
                return False
        return True


def _home(path: Path, mission: dict[str, Any]) -> tuple[float, float, float]:
    raw = mission.get("plannedHomePosition")
    if not (isinstance(raw, list) and len(raw) == 3
            and all(isinstance(v, int | float) and math.isfinite(v) for v in raw)):
        raise FileError(f"{path}: mission.plannedHomePosition must be [lat, lon, alt AMSL]")
    return float(raw[0]), float(raw[1]), float(raw[2])


def import_plan(path: str | Path, *, strict: bool = False) -> PlanImport:
    """Read a .plan; FileError naming the file and the item index for anything refused."""
    p = Path(path)
    try:  # bounded as the YAML missions are: size, nesting
        doc = read_json(p, max_bytes=MAX_BYTES, max_depth=MAX_DEPTH)
    except BoundError as exc:
        raise FileError(str(exc)) from None
    mission = doc.get("mission") if isinstance(doc, dict) else None
    if not isinstance(mission, dict) or doc.get("fileType") != "Plan":
        raise FileError(f"{p}: not a QGroundControl plan (fileType Plan with a mission)")
    home = _home(p, mission)
    hover = mission.get("hoverSpeed")
    speed = float(hover) if isinstance(hover, int | float) and hover > 0 else DEFAULT_SPEED_M_S
    r = _Reader(p, home, strict, speed)
    items = mission.get("items") or []
    if not isinstance(items, list):
        raise FileError(f"{p}: mission.items must be a list")
    for i, item in enumerate(items):
        if not r.item(f"mission.items[{i}]", item):
            if i + 1 < len(items):
                r.warnings.append(f"{p}: mission.items[{i + 1}..{len(items) - 1}] after the "
                                  f"{r.end_action} at mission.items[{i}] are not flown")
            break
    if not any("to" in s for s in r.segments):
        raise FileError(f"{p}: the plan has no waypoint")
    if r.takeoff_alt is None:  # PX4 inserts a take-off to the first waypoint's altitude
        first = next(s["to"] for s in r.segments if "to" in s)
        r.takeoff_alt = max(MIS_TAKEOFF_ALT_M, -first[2])
        r.warnings.append(f"{p}: no takeoff item: taking off to {r.takeoff_alt:.1f} m above "
                          "home (the first waypoint's altitude, at least PX4's MIS_TAKEOFF_ALT)")
    data: dict[str, Any] = {"name": p.stem, "frame": "ned", "takeoff_altitude_m": r.takeoff_alt,
                            "start": [0.0, 0.0, -r.takeoff_alt], "segments": r.segments,
                            "end_action": r.end_action,
                            "description": f"imported from {p.name}"}
    try:
        m = Mission.model_validate(data)
    except ValidationError as exc:
        keys, msg = first_error(exc)
        where = PlanImport(Mission.model_construct(), p, r.item_of_segment, r.speed_of_segment,
                           r.takeoff_item).locate(keys)
        raise FileError(f"{where}: {msg}") from None
    return PlanImport(m, p, r.item_of_segment, r.speed_of_segment, r.takeoff_item, r.warnings)


def load_plan(path: str | Path, *, strict: bool = False) -> Mission:
    return import_plan(path, strict=strict).mission
