"""Faults in a drone engineer's words ("rotor 3 (front-left) at 70 % thrust"), for titles and
tables, and the scenario files by short name (`f1star`, as `sitl run --vehicle hummingbird`).

Offline and demo side only: it reads sitl's fault objects, which the flight path never imports.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

from mtcommon.data import resolve
from sitl.faults import AttitudeBias, EstimateBias, Fault, ImuRotation, ThrustLoss, Wind
from sitl.vehicle import ROTOR_NAMES

COMPASS = ("north", "north-east", "east", "south-east", "south", "south-west", "west",
           "north-west")


def scenario_path(name_or_path: str | Path) -> Path:
    """A shipped scenario by short name (params/scenarios/NAME.yaml) or any scenario file;
    FileNotFoundError naming the ones there are."""
    return resolve("scenarios", name_or_path)


def _from_compass(north: float, east: float) -> str:
    """Where a wind blowing (north, east) m/s comes from, to the nearest of eight points."""
    bearing = math.degrees(math.atan2(-east, -north)) % 360.0
    return COMPASS[round(bearing / 45.0) % 8]


def _what(f: Fault) -> str:
    if isinstance(f, ThrustLoss):
        return f"rotor {f.rotor} ({ROTOR_NAMES[f.rotor - 1]}) at {100 * f.efficiency:g} % thrust"
    if isinstance(f, AttitudeBias):
        parts = [f"{name} {value:+.2f} rad" for name, value in
                 (("roll", f.roll_rad), ("pitch", f.pitch_rad)) if value]
        return "attitude command biased " + (", ".join(parts) or "by 0 rad")
    if isinstance(f, Wind):
        speed = math.hypot(f.north_m_s, f.east_m_s)
        words = f"wind {speed:.1f} m/s from the {_from_compass(f.north_m_s, f.east_m_s)}" \
            if speed > 0 else "no mean wind"
        if f.down_m_s:
            words += f", {f.down_m_s:+.1f} m/s down"
        return words + (f", gusts {f.gust_m_s:g} m/s RMS" if f.gust_m_s else "")
    if isinstance(f, ImuRotation):
        return f"IMU mounted {f.roll_deg:+g} deg roll, {f.pitch_deg:+g} deg pitch off"
    if isinstance(f, EstimateBias):
        return (f"position estimate off by {f.north_m:+g} m north, {f.east_m:+g} m east, "
                f"{f.down_m:+g} m down")
    return f.kind.replace("_", " ")


def describe(f: Fault) -> str:
    """One fault with its timing: `rotor 4 (rear-right) at 60 % thrust from 4 s`."""
    words = _what(f)
    if f.onset_s > 0:
        words += f" from {f.onset_s:g} s"
    if f.ramp_s > 0:
        words += f", ramping over {f.ramp_s:g} s"
    return words


def describe_all(faults: Sequence[Fault]) -> str:
    return "; ".join(describe(f) for f in faults) or "no fault"


def first_onset_s(faults: Sequence[Fault]) -> float | None:
    """When the first fault starts (s, the simulator's clock), None without faults."""
    return min((f.onset_s for f in faults), default=None)
