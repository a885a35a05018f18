"""Missions in YAML: where to fly, how fast, what to avoid, and what to do at the end.

Positions are local NED metres (north, east, down); a file may say `frame: enu` and give
(east, north, up), converted on load. Between waypoints the path is minimum-jerk; a `hold`
stops at the last waypoint for that long. Errors name the file, the line and the key.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Discriminator, Field, Tag, model_validator

from companion.trajectory import Trajectory, concatenate, hold, through
from mtcommon.yamlio import FileError, locate, read_yaml, validated

Vec3 = tuple[float, float, float]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class Waypoint(_Strict):
    """Fly to `to` at a cruise speed or in a given time."""

    to: Vec3 = Field(description="where to fly, m: local NED (north, east, down) about home, "
                     "so z is negative above home; (east, north, up) with frame enu")
    speed_m_s: float | None = Field(
        default=None, gt=0, le=20,
        description="cruise speed, m/s: the path's peak on this leg, never exceeded (PX4's "
        "meaning); the leg's average is lower (mission check reports it)")
    duration_s: float | None = Field(default=None, gt=0, le=3600,
                                     description="the leg's time, s (instead of speed_m_s)")

    @model_validator(mode="after")
    def _one_timing(self) -> Waypoint:
        if (self.speed_m_s is None) == (self.duration_s is None):
            raise ValueError("give exactly one of speed_m_s or duration_s")
        return self


class Hold(_Strict):
    """Stay at the last waypoint."""

    hold_s: float = Field(gt=0, le=3600, description="how long to stay at the last waypoint, s")


def _segment_kind(v: Any) -> str:
    return "hold" if (isinstance(v, dict) and "hold_s" in v) or isinstance(v, Hold) else "waypoint"


Segment = Annotated[Annotated[Waypoint, Tag("waypoint")] | Annotated[Hold, Tag("hold")],
                    Discriminator(_segment_kind)]


class Obstacle(_Strict):
    """A vertical cylinder: centre (north, east) or (east, north) with frame enu, radius."""

    center: tuple[float, float] = Field(description="centre, m: (north, east) about home; "
                                        "(east, north) with frame enu")
    radius_m: float = Field(gt=0, le=1000, description="radius, m: the path keeps this plus "
                            "the vehicle's half-span away from the centre")


class Mission(_Strict):
    """A mission: take off above home, fly to `start`, fly the segments, then the end action
    (docs/missions.md)."""

    name: str = Field(min_length=1, description="the mission's name (in logs and file names)")
    description: str = Field(default="", description="free text")
    frame: Literal["ned", "enu"] = Field(
        default="ned", description="ned: (north, east, down) m about home, z negative above "
        "home; enu: (east, north, up), converted on load")
    takeoff_altitude_m: float = Field(
        default=2.5, gt=0.3, le=120,
        description="take-off altitude above home, m (PX4's MIS_TAKEOFF_ALT default 2.5)")
    start: Vec3 = Field(description="where the mission begins, m, in `frame` about home "
                        "(reached from the take-off point at 0.5 m/s): [0, 0, -2] is 2 m above home")
    segments: list[Segment] = Field(min_length=1, description="waypoints ({to, speed_m_s} or "
                                    "{to, duration_s}) and holds ({hold_s}), flown in order")
    end_action: Literal["hold", "land", "return"] = Field(
        default="land", description="after the last segment: hold (PX4 Hold), land where the "
        "vehicle is, or return (PX4 Return: to home, then land)")
    obstacles: list[Obstacle] = Field(default=[], description="vertical cylinders the path "
                                      "must keep clear of (checked, and drawn by mission plot)")
    faults: list[dict[str, Any]] | None = Field(
        default=None, description="faults the SITL injects during the mission (read by the "
        "SITL only; docs/faults.md)")

    @model_validator(mode="after")
    def _needs_a_waypoint(self) -> Mission:
        if not any(isinstance(s, Waypoint) for s in self.segments):
            raise ValueError("segments: a mission needs at least one waypoint")
        return self

    # --------------------------------------------------------------- NED views
    def _ned(self, v: Vec3) -> np.ndarray:
        a = np.asarray(v, dtype=float)
        return a if self.frame == "ned" else np.array([a[1], a[0], -a[2]])

    @property
    def start_ned(self) -> np.ndarray:
        return self._ned(self.start)

    def obstacles_ned(self) -> list[tuple[np.ndarray, float]]:
        out = []
        for o in self.obstacles:
            c = np.asarray(o.center, dtype=float)
            out.append((c if self.frame == "ned" else c[::-1].copy(), o.radius_m))
        return out

    def trajectory(self) -> Trajectory:
        """The desired trajectory: minimum-jerk chains between holds, NED. A waypoint's
        `speed_m_s` is its cruise speed (the path's peak on that leg, as PX4 flies it), its
        `duration_s` the leg's time."""
        pieces: list[Trajectory] = []
        chain = [self.start_ned]
        durations: list[float | None] = []
        cruise: list[float | None] = []

        def close_chain() -> None:
            pieces.append(through(np.array(chain), durations=durations, cruise=cruise))

        for seg in self.segments:
            if isinstance(seg, Hold):
                if durations:
                    close_chain()
                    chain, durations, cruise = [chain[-1]], [], []
                pieces.append(hold(chain[-1], seg.hold_s))
                continue
            p = self._ned(seg.to)
            if float(np.linalg.norm(p - chain[-1])) < 1e-6:
                raise ValueError(f"waypoint {list(seg.to)} repeats the previous point")
            durations.append(seg.duration_s)
            cruise.append(seg.speed_m_s)
            chain.append(p)
        if durations:
            close_chain()
        return concatenate(pieces)


def load_located(path: str | Path) -> tuple[Mission, Callable[[Sequence[str | int]], str]]:
    """A mission file parsed and validated, and a function naming `file:line: key` for a key
    path into it (the mission check's errors); FileError naming file, line and key."""
    data, root = read_yaml(path)
    mission = validated(Mission, data, path, root,
                        "a mission is a mapping with name, start and segments")
    try:
        mission.trajectory()  # geometry errors (repeated waypoints) are errors of the file too
    except ValueError as exc:
        raise FileError(f"{locate(path, root, ['segments'])}: {exc}") from None
    return mission, lambda keys: locate(path, root, keys)


def load_mission(path: str | Path) -> Mission:
    """Parse and validate a mission file; raise FileError naming file, line and key."""
    return load_located(path)[0]
