"""Gain profiles of the fixed flight controller, from params/fc/*.yaml."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import NamedTuple

from mtcommon.data import resolve
from mtcommon.yamlio import ParamsError, load_located, quantities


class FCGains(NamedTuple):
    """The cascade's gains and limits as the numba kernels read them (SI, acceleration units)."""

    pos_p_xy: float  # 1/s
    pos_p_z: float
    vel_p_xy: float  # 1/s
    vel_p_z: float
    vel_i_xy: float  # 1/s^2
    vel_i_z: float
    vel_d_xy: float  # -
    vel_d_z: float
    vel_i_lim_xy: float  # m/s^2
    vel_i_lim_z: float
    att_p_roll: float  # 1/s
    att_p_pitch: float
    att_p_yaw: float
    rate_p_roll: float  # 1/s (rad/s^2 per rad/s)
    rate_p_pitch: float
    rate_p_yaw: float
    rate_i_roll: float  # 1/s^2
    rate_i_pitch: float
    rate_i_yaw: float
    rate_d_roll: float  # -
    rate_d_pitch: float
    rate_d_yaw: float
    rate_i_lim_roll: float  # rad/s^2
    rate_i_lim_pitch: float
    rate_i_lim_yaw: float
    tilt_max: float  # rad
    rate_max_roll: float  # rad/s
    rate_max_pitch: float
    rate_max_yaw: float
    vel_max_xy: float  # m/s
    vel_max_up: float
    vel_max_down: float
    thrust_min: float  # fraction of maximum thrust
    thrust_max: float
    idle_thrust: float


# a profile file's keys -> (the FCGains field they set, their unit)
FILE_KEYS = {
    "position_p_xy": ("pos_p_xy", "1/s"), "position_p_z": ("pos_p_z", "1/s"),
    "velocity_p_xy": ("vel_p_xy", "1/s"), "velocity_p_z": ("vel_p_z", "1/s"),
    "velocity_i_xy": ("vel_i_xy", "1/s^2"), "velocity_i_z": ("vel_i_z", "1/s^2"),
    "velocity_d_xy": ("vel_d_xy", "1"), "velocity_d_z": ("vel_d_z", "1"),
    "velocity_i_limit_xy": ("vel_i_lim_xy", "m/s^2"), "velocity_i_limit_z": ("vel_i_lim_z", "m/s^2"),
    "attitude_p_roll": ("att_p_roll", "1/s"), "attitude_p_pitch": ("att_p_pitch", "1/s"),
    "attitude_p_yaw": ("att_p_yaw", "1/s"),
    "rate_p_roll": ("rate_p_roll", "1/s"), "rate_p_pitch": ("rate_p_pitch", "1/s"),
    "rate_p_yaw": ("rate_p_yaw", "1/s"),
    "rate_i_roll": ("rate_i_roll", "1/s^2"), "rate_i_pitch": ("rate_i_pitch", "1/s^2"),
    "rate_i_yaw": ("rate_i_yaw", "1/s^2"),
    "rate_d_roll": ("rate_d_roll", "1"), "rate_d_pitch": ("rate_d_pitch", "1"),
    "rate_d_yaw": ("rate_d_yaw", "1"),
    "rate_i_limit_roll": ("rate_i_lim_roll", "rad/s^2"),
    "rate_i_limit_pitch": ("rate_i_lim_pitch", "rad/s^2"),
    "rate_i_limit_yaw": ("rate_i_lim_yaw", "rad/s^2"),
    "tilt_max": ("tilt_max", "rad"),
    "rate_max_roll": ("rate_max_roll", "rad/s"), "rate_max_pitch": ("rate_max_pitch", "rad/s"),
    "rate_max_yaw": ("rate_max_yaw", "rad/s"),
    "velocity_max_xy": ("vel_max_xy", "m/s"), "velocity_max_up": ("vel_max_up", "m/s"),
    "velocity_max_down": ("vel_max_down", "m/s"),
    "thrust_min": ("thrust_min", "1"), "thrust_max": ("thrust_max", "1"),
    "idle_thrust": ("idle_thrust", "1"),
}


@dataclass(frozen=True)
class FCProfile:
    """A named, validated gain profile (`px4` or `pd`, or a user's file)."""

    name: str
    description: str
    gains: FCGains
    source: Path | None = None

    @property
    def has_integrators(self) -> bool:
        g = self.gains
        return any(v > 0 for v in (g.vel_i_xy, g.vel_i_z, g.rate_i_roll, g.rate_i_pitch, g.rate_i_yaw))


def load_fc(name_or_path: str | Path = "px4") -> FCProfile:
    """Load and check a gain profile (a shipped name such as `px4`, `pd`, or a path)."""
    path = resolve("fc", name_or_path)
    doc = load_located(path)
    q = quantities(doc, {k: unit for k, (_, unit) in FILE_KEYS.items()})
    for key, value in q.items():
        if value < 0:
            raise ParamsError(f"{doc.where(key, 'value')}: must not be negative, got {value}")
    if not 0 < q["tilt_max"] < 1.5:
        raise ParamsError(f"{doc.where('tilt_max', 'value')}: must lie in (0, 1.5) rad")
    if not 0 <= q["thrust_min"] < q["thrust_max"] <= 1:
        raise ParamsError(f"{doc.where('thrust_min')}: need 0 <= thrust_min < thrust_max <= 1")
    gains = FCGains(**{field: q[key] for key, (field, _) in FILE_KEYS.items()})
    return FCProfile(str(doc.data.get("name", path.stem)), str(doc.data.get("description", "")),
                     gains, path)


def retuned(profile: FCProfile, changes: Mapping[str, float]) -> FCProfile:
    """The profile with some gains changed, by their params/fc/ keys (velocity_p_z: 6.0 is
    MPC_Z_VEL_P_ACC 6): a vehicle tuned otherwise than the profile its models were made for."""
    unknown = sorted(set(changes) - set(FILE_KEYS))
    if unknown:
        raise ParamsError(f"unknown FC gain {', '.join(unknown)} (known: {', '.join(FILE_KEYS)})")
    for key, value in changes.items():
        if not value >= 0:  # NaN too
            raise ParamsError(f"FC gain {key}: must not be negative, got {value}")
    fields = {FILE_KEYS[k][0]: float(v) for k, v in changes.items()}
    return replace(profile, gains=profile.gains._replace(**fields))
