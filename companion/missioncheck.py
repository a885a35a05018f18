"""The mission check that knows the world: ground, fence, obstacles, and what the vehicle can fly.

Every bound comes from params/mission-limits.yaml (per vehicle, each value with its source) or
from the flight controller's fence parameters (params/mavlink.yaml: GF_MAX_HOR_DIST,
GF_MAX_VER_DIST). The desired path is sampled densely on every segment, so what is checked is
what the Tracker will fly, not only the waypoints. Problems name the file and line (YAML) or
the item index (`.plan`), all of them at once.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from companion.mission import Hold, Mission, Waypoint, load_located
from companion.plan import import_plan
from companion.trajectory import Trajectory
from mtcommon.data import params_dir
from mtcommon.yamlio import FileError, read_yaml, validated

Locator = Callable[[Sequence[str | int]], str]
SAMPLES_PER_SEGMENT = 400  # the peaks of a quintic are smooth: 400 samples find them to 1e-5
DEFAULT_VEHICLE = "hummingbird"  # the SITL's default vehicle (`sitl run --vehicle`)


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Quantity(_Strict):
    value: float = Field(ge=0.0)
    unit: str
    source: str = Field(min_length=1)


class VehicleLimits(_Strict):
    half_span_m: Quantity
    speed_horizontal_max_m_s: Quantity
    speed_up_max_m_s: Quantity
    speed_down_max_m_s: Quantity
    accel_horizontal_max_m_s2: Quantity
    accel_up_max_m_s2: Quantity
    accel_down_max_m_s2: Quantity
    distance_max_m: Quantity


class LimitsFile(_Strict):
    clearance_min_m: Quantity
    fence_margin_m: Quantity
    obstacle_margin_m: Quantity
    vehicles: dict[str, VehicleLimits]


@dataclass(frozen=True)
class Limits:
    """The bounds one check applies (m, m/s, m/s^2); a fence value of 0 disables it, as in PX4."""

    vehicle: str
    clearance_min_m: float
    fence_margin_m: float
    obstacle_margin_m: float
    fence_horizontal_m: float
    fence_ceiling_m: float
    v: VehicleLimits


def load_limits(vehicle: str = DEFAULT_VEHICLE, path: Path | None = None,
                fence_path: Path | None = None) -> Limits:
    """The bounds for `vehicle`, from params/mission-limits.yaml and the SITL's GF_* defaults."""
    p = path or params_dir() / "mission-limits.yaml"
    data, root = read_yaml(p)
    f = validated(LimitsFile, data, p, root, "mission limits are a mapping (clearance_min_m, ...)")
    if vehicle not in f.vehicles:
        raise FileError(f"{p}: no mission limits for vehicle {vehicle!r} "
                        f"(known: {', '.join(f.vehicles)})")
    fp = fence_path or params_dir() / "mavlink.yaml"
    fdata, _ = read_yaml(fp)

    def fence(name: str) -> float:
        entry = fdata.get(name) if isinstance(fdata, dict) else None
        if not isinstance(entry, dict) or not isinstance(entry.get("default"), int | float):
            raise FileError(f"{fp}: {name} needs a numeric default (the geofence)")
        return float(entry["default"])

    return Limits(vehicle, f.clearance_min_m.value, f.fence_margin_m.value,
                  f.obstacle_margin_m.value, fence("GF_MAX_HOR_DIST"), fence("GF_MAX_VER_DIST"),
                  f.vehicles[vehicle])


@dataclass(frozen=True)
class SegmentFigures:
    """What `mission check` reports of one segment: length (m), time (s), speeds (m/s)."""

    index: int
    kind: str
    length_m: float
    duration_s: float
    average_m_s: float
    peak_m_s: float


@dataclass
class CheckReport:
    errors: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    segments: list[SegmentFigures] = field(default_factory=list)
    duration_s: float = 0.0


def _segment_samples(traj: Trajectory, j: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = np.linspace(traj.knots[j], traj.knots[j + 1], SAMPLES_PER_SEGMENT)
    return traj.sample(t)


def _height(up: float) -> str:
    return f"{up:.2f} m above home" if up >= 0 else f"{-up:.2f} m below home"


def _keys(seg: object, i: int) -> list[str | int]:
    return ["segments", i, "to"] if isinstance(seg, Waypoint) else ["segments", i]


def check_mission(mission: Mission, limits: Limits, locate: Locator) -> CheckReport:
    """Every problem of `mission` against the world and the vehicle, each located by `locate`."""
    rep = CheckReport()
    err = rep.errors.append
    lim = limits.v
    ceiling = limits.fence_ceiling_m - limits.fence_margin_m if limits.fence_ceiling_m > 0 else np.inf
    radius = (limits.fence_horizontal_m - limits.fence_margin_m
              if limits.fence_horizontal_m > 0 else np.inf)
    reach = min(radius, lim.distance_max_m.value)
    start = mission.start_ned
    up0 = -float(start[2])
    if up0 < limits.clearance_min_m:
        z = float(start[2])
        sign = (f" (NED: z = {z:+.2f} m is down; z = {-z:.2f} would be {z:.2f} m above home)"
                if z > 0 else "")
        err(f"{locate(['start'])}: the start is {_height(up0)}, under the minimum clearance "
            f"{limits.clearance_min_m} m{sign}")
    to = mission.takeoff_altitude_m
    if to < limits.clearance_min_m or to > ceiling:
        err(f"{locate(['takeoff_altitude_m'])}: takeoff altitude {to} m is outside "
            f"[{limits.clearance_min_m}, {ceiling:.1f}] m (the clearance and the fence ceiling "
            f"GF_MAX_VER_DIST {limits.fence_ceiling_m} m less {limits.fence_margin_m} m)")
    if float(np.hypot(*start[:2])) > reach:
        err(f"{locate(['start'])}: the start is {np.hypot(*start[:2]):.0f} m from home, beyond "
            f"{reach:.0f} m")
    obstacles = mission.obstacles_ned()
    keep_out = [(c, r + lim.half_span_m.value + limits.obstacle_margin_m) for c, r in obstacles]
    for k, (c, r) in enumerate(keep_out):
        # the transfer from the take-off point above home to the start is a straight line
        a, b = np.array([0.0, 0.0]), start[:2]
        s = np.clip(np.dot(c - a, b - a) / max(float(np.dot(b - a, b - a)), 1e-12), 0.0, 1.0)
        if float(np.linalg.norm(a + s * (b - a) - c)) < r:
            err(f"{locate(['obstacles', k])}: the transfer from above home to the start passes "
                f"through obstacle {k} (its radius plus the vehicle's half-span, {r:.2f} m)")
    traj = mission.trajectory()
    rep.duration_s = traj.duration
    for i, seg in enumerate(mission.segments):
        _check_segment(rep, mission, traj, i, seg, limits, locate, ceiling, reach, keep_out)
    return rep


def _check_segment(rep: CheckReport, mission: Mission, traj: Trajectory, i: int,
                   seg: Waypoint | Hold, limits: Limits, locate: Locator, ceiling: float,
                   reach: float, keep_out: list[tuple[np.ndarray, float]]) -> None:
    err = rep.errors.append
    lim = limits.v
    where = locate(_keys(seg, i))
    p, v, a = _segment_samples(traj, i)
    duration = float(traj.knots[i + 1] - traj.knots[i])
    length = float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())
    speed = np.linalg.norm(v, axis=1)
    rep.segments.append(SegmentFigures(i, "hold" if isinstance(seg, Hold) else "waypoint",
                                       length, duration, length / duration, float(speed.max())))
    if isinstance(seg, Hold):
        return
    up = -p[:, 2]
    if up.min() < limits.clearance_min_m:
        err(f"{where}: the path comes down to {_height(float(up.min()))}, under the minimum "
            f"clearance {limits.clearance_min_m} m (NED z {-float(up.min()):+.2f} m: down is "
            "positive)")
    if up.max() > ceiling:
        err(f"{where}: the path climbs to {up.max():.1f} m above home, over the fence ceiling "
            f"(GF_MAX_VER_DIST {limits.fence_ceiling_m} m less {limits.fence_margin_m} m)")
    dist = float(np.hypot(p[:, 0], p[:, 1]).max())
    if dist > reach:
        err(f"{where}: the path reaches {dist:.0f} m from home, beyond {reach:.0f} m (the "
            f"{limits.vehicle}'s {lim.distance_max_m.value:.0f} m and the fence GF_MAX_HOR_DIST "
            f"{limits.fence_horizontal_m:.0f} m less {limits.fence_margin_m} m)")
    timing = locate(["segments", i, "speed_m_s" if seg.speed_m_s is not None else "duration_s"])
    bounds = [
        (float(np.hypot(v[:, 0], v[:, 1]).max()), lim.speed_horizontal_max_m_s, "horizontal speed"),
        (float(-v[:, 2].min()), lim.speed_up_max_m_s, "climb speed"),
        (float(v[:, 2].max()), lim.speed_down_max_m_s, "descent speed"),
        (float(np.hypot(a[:, 0], a[:, 1]).max()), lim.accel_horizontal_max_m_s2,
         "horizontal acceleration"),
        (float(-a[:, 2].min()), lim.accel_up_max_m_s2, "upward acceleration"),
        (float(a[:, 2].max()), lim.accel_down_max_m_s2, "downward acceleration"),
    ]
    for peak, bound, what in bounds:
        if peak > bound.value * (1.0 + 1e-6):
            err(f"{timing}: the path's {what} peaks at {peak:.2f} {bound.unit}, over the "
                f"{limits.vehicle}'s {bound.value} {bound.unit} ({bound.source})")
    for k, (c, r) in enumerate(keep_out):
        d = np.linalg.norm(p[:, :2] - c, axis=1)
        if d.min() < r:
            err(f"{where}: the path passes {d.min():.2f} m from obstacle {k}'s centre, inside "
                f"its radius plus the vehicle's half-span ({r:.2f} m): through the obstacle "
                f"({locate(['obstacles', k])})")


@dataclass
class Checked:
    """A mission file loaded and checked: the mission, its report, its plan warnings."""

    mission: Mission
    report: CheckReport


def load_checked(path: str | Path, *, vehicle: str = DEFAULT_VEHICLE,
                 strict: bool = False) -> Checked:
    """A mission from YAML or a QGroundControl .plan (by extension), checked; FileError listing
    every problem, one a line, each with its file and line or item index."""
    p = Path(path)
    warnings: list[str] = []
    locate: Locator
    if p.suffix == ".plan":
        imported = import_plan(p, strict=strict)
        mission, locate, warnings = imported.mission, imported.locate, imported.warnings
    else:
        mission, locate = load_located(p)
    report = check_mission(mission, load_limits(vehicle), locate)
    report.warnings[:0] = warnings
    if report.errors:
        n = len(report.errors)
        raise FileError(f"{p}: the mission is refused ({n} problem{'s' if n > 1 else ''}):\n  "
                        + "\n  ".join(report.errors))
    return Checked(mission, report)
