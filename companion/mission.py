"""Missions in YAML: where to fly, how fast, what to avoid, and what to do at the end.

Positions are local NED metres (north, east, down); a file may say `frame: enu` and give
(east, north, up), converted on load. Between waypoints the path is minimum-jerk; a `hold`
stops at the last waypoint for that long. Errors name the file, the line and the key.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Discriminator, Field, Tag, model_validator

from companion.trajectory import Trajectory, concatenate, hold, through
from companion.yamlfile import FileError, locate, read_yaml, validated

Vec3 = tuple[float, float, float]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class Waypoint(_Strict):
    """Fly to `to` with an average speed or in a given time."""

    to: Vec3
    speed_m_s: float | None = Field(default=None, gt=0, le=20)
    duration_s: float | None = Field(default=None, gt=0, le=3600)

    @model_validator(mode="after")
    def _one_timing(self) -> Waypoint:
        if (self.speed_m_s is None) == (self.duration_s is None):
            raise ValueError("give exactly one of speed_m_s or duration_s")
        return self


class Hold(_Strict):
    hold_s: float = Field(gt=0, le=3600)


def _segment_kind(v: Any) -> str:
    return "hold" if (isinstance(v, dict) and "hold_s" in v) or isinstance(v, Hold) else "waypoint"


Segment = Annotated[Annotated[Waypoint, Tag("waypoint")] | Annotated[Hold, Tag("hold")],
                    Discriminator(_segment_kind)]


class Obstacle(_Strict):
    """A vertical cylinder: centre (north, east) or (east, north) with frame enu, radius."""

    center: tuple[float, float]
    radius_m: float = Field(gt=0, le=1000)


class Mission(_Strict):
    name: str = Field(min_length=1)
    description: str = ""
    frame: Literal["ned", "enu"] = "ned"
    takeoff_altitude_m: float = Field(default=2.5, gt=0.3, le=120)
    start: Vec3
    segments: list[Segment] = Field(min_length=1)
    end_action: Literal["hold", "land", "return"] = "land"
    obstacles: list[Obstacle] = []
    faults: list[dict[str, Any]] | None = None  # read by the SITL only (docs/faults.md)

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
        """The desired trajectory: minimum-jerk chains between holds, NED."""
        pieces: list[Trajectory] = []
        chain = [self.start_ned]
        durations: list[float] = []
        for seg in self.segments:
            if isinstance(seg, Hold):
                if durations:
                    pieces.append(through(np.array(chain), durations=durations))
                    chain, durations = [chain[-1]], []
                pieces.append(hold(chain[-1], seg.hold_s))
                continue
            p = self._ned(seg.to)
            length = float(np.linalg.norm(p - chain[-1]))
            if length < 1e-6:
                raise ValueError(f"waypoint {list(seg.to)} repeats the previous point")
            durations.append(seg.duration_s or length / float(seg.speed_m_s or 1.0))
            chain.append(p)
        if durations:
            pieces.append(through(np.array(chain), durations=durations))
        return concatenate(pieces)


def load_mission(path: str | Path) -> Mission:
    """Parse and validate a mission file; raise FileError naming file, line and key."""
    data, root = read_yaml(path)
    mission = validated(Mission, data, path, root,
                        "a mission is a mapping with name, start and segments")
    try:
        mission.trajectory()  # geometry errors (repeated waypoints) are errors of the file too
    except ValueError as exc:
        raise FileError(f"{locate(path, root, ['segments'])}: {exc}") from None
    return mission
