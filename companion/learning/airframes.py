"""A distribution of airframes and controller gains for meta-training (issue 16, item 4).

A dataset spec may carry `airframes:` (vehicle physics) and `gains:` (the fixed controller's
gains) as ranges; `count` vehicles are drawn from them and task i flies vehicle i % count, so
that a vehicle the model was never trained on (PX4's own quad) is one more task, adapted in
flight like a fault. Every range is [low, high] in SI units; a positive range is drawn
log-uniformly (scale parameters: a factor of two up weighs like a factor of two down), one that
starts at 0 uniformly. The physics is derived so that each draw is a consistent quad-X: the arm
grows with the cube root of the mass, the inertia is a ratio of m L^2, the thrust coefficient
follows from the thrust-to-weight ratio at the drawn maximum rotor speed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from mtcommon.yamlio import Located, ParamsError
from sitl.fcparams import FILE_KEYS, FCProfile
from sitl.vehicle import GRAVITY, Vehicle

# name -> (what it sets, unit); every key is required when `airframes:` is given, so that a
# spec states its whole distribution
AIRFRAME_RANGES = {
    "mass": "kg",
    "arm_length_per_cbrt_mass": "m/kg^(1/3)",  # arm length = this * mass^(1/3)
    "inertia_ratio": "1",  # J_xx = J_yy = this * m * L^2
    "yaw_inertia_ratio": "1",  # J_zz / J_xx
    "thrust_to_weight": "1",  # 4 * maximum rotor thrust / (m g)
    "rotor_speed_max": "rad/s",
    "moment_to_thrust": "m",  # k_m / k_f, the yaw moment per newton of thrust
    "motor_time_constant_up": "s",
    "motor_down_to_up": "1",  # the spin-down time constant over the spin-up one
    "rotor_drag_coefficient": "kg/rad",
    "induced_inflow_coefficient": "kg/rad",
    "parasitic_drag_xy": "N/(m/s)^2",
    "parasitic_drag_z_to_xy": "1",
}
# gains: any key of an FC profile file (absolute values in its units), and one factor for the
# rate loops, whose acceleration-unit gains scale with a vehicle's torque authority
RATE_LOOP_SCALE = "rate_loop_scale"
_RATE_FIELDS = tuple(f"rate_{t}_{a}" for t in ("p", "i", "d") for a in ("roll", "pitch", "yaw"))
MAX_DRAWS = 10_000


@dataclass(frozen=True)
class Draw:
    """One drawn vehicle: its physics, its controller, and what was drawn (for meta.json)."""

    vehicle: Vehicle
    fc: FCProfile
    values: dict[str, float]


@dataclass(frozen=True)
class AirframeDistribution:
    count: int
    seed: int
    airframes: dict[str, tuple[float, float]]  # empty: the spec's vehicle, undrawn
    gains: dict[str, tuple[float, float]]  # empty: the spec's FC profile, undrawn

    def draws(self, vehicle: Vehicle, fc: FCProfile) -> list[Draw]:
        """`count` vehicles; the spec's vehicle and profile give what is not drawn (the
        battery, and every gain without a range)."""
        rng = np.random.default_rng([self.seed, 0xA1F])
        return [self._draw(rng, j, vehicle, fc) for j in range(self.count)]

    def _draw(self, rng: np.random.Generator, j: int, base: Vehicle, fc: FCProfile) -> Draw:
        values = {k: _sample(rng, lo, hi) for k, (lo, hi) in self.airframes.items()}
        values |= {f"gain.{k}": _sample(rng, lo, hi) for k, (lo, hi) in self.gains.items()}
        v = base
        if self.airframes:
            m = values["mass"]
            arm = values["arm_length_per_cbrt_mass"] * m ** (1.0 / 3.0)
            jxx = values["inertia_ratio"] * m * arm * arm
            omega = values["rotor_speed_max"]
            k_f = values["thrust_to_weight"] * m * GRAVITY / (4.0 * omega * omega)
            tau = values["motor_time_constant_up"]
            c_xy = values["parasitic_drag_xy"]
            v = replace(base, name=f"{base.name}-draw-{j:03d}",
                        description=f"drawn from the airframe distribution (draw {j})",
                        mass=m, inertia=(jxx, jxx, values["yaw_inertia_ratio"] * jxx),
                        arm_length=arm, thrust_coefficient=k_f,
                        moment_coefficient=values["moment_to_thrust"] * k_f,
                        rotor_speed_max=omega, motor_time_constant_up=tau,
                        motor_time_constant_down=values["motor_down_to_up"] * tau,
                        rotor_drag_coefficient=values["rotor_drag_coefficient"],
                        induced_inflow_coefficient=values["induced_inflow_coefficient"],
                        parasitic_drag=(c_xy, c_xy, values["parasitic_drag_z_to_xy"] * c_xy),
                        source=None)
        g = fc.gains._asdict()
        for key in self.gains:
            if key == RATE_LOOP_SCALE:
                continue
            g[FILE_KEYS[key][0]] = values[f"gain.{key}"]
        if RATE_LOOP_SCALE in self.gains:
            s = values[f"gain.{RATE_LOOP_SCALE}"]
            for name in _RATE_FIELDS:
                g[name] *= s
        profile = replace(fc, name=f"{fc.name}-draw-{j:03d}", gains=type(fc.gains)(**g),
                          source=None)
        return Draw(v, profile, values)


def _sample(rng: np.random.Generator, lo: float, hi: float) -> float:
    if lo == hi:
        return lo
    if lo > 0:
        return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
    return float(rng.uniform(lo, hi))


def _ranges(doc: Located, section: str, allowed: set[str], required: bool) -> dict[str, tuple[float, float]]:
    spec = doc.data[section]
    out: dict[str, tuple[float, float]] = {}
    for key, value in spec.items():
        if key in ("count", "seed"):
            continue
        if key not in allowed:
            raise ParamsError(f"{doc.where(section, key)}: unknown range; expected one of "
                              f"{', '.join(sorted(allowed))}")
        if (not isinstance(value, list) or len(value) != 2
                or not all(isinstance(x, int | float) and not isinstance(x, bool) for x in value)):
            raise ParamsError(f"{doc.where(section, key)}: expected [low, high], two numbers")
        lo, hi = float(value[0]), float(value[1])
        if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo <= hi):
            raise ParamsError(f"{doc.where(section, key)}: need 0 <= low <= high, got {value}")
        out[key] = (lo, hi)
    missing = sorted(allowed - set(out)) if required else []
    if missing:
        raise ParamsError(f"{doc.where(section)}: missing {', '.join(missing)} (an airframe "
                          "distribution states every range)")
    return out


def load_distribution(doc: Located) -> AirframeDistribution | None:
    """The spec's `airframes:` and `gains:` sections, or None when it has neither."""
    d: dict[str, Any] = doc.data
    if "airframes" not in d and "gains" not in d:
        return None
    for section in ("airframes", "gains"):
        if section in d and not isinstance(d[section], dict):
            raise ParamsError(f"{doc.where(section)}: expected a mapping of ranges")
    owner = "airframes" if "airframes" in d else "gains"
    count, seed = d[owner].get("count"), d[owner].get("seed", 0)
    if not isinstance(count, int) or isinstance(count, bool) or not 1 <= count <= MAX_DRAWS:
        raise ParamsError(f"{doc.where(owner, 'count')}: expected a whole number of vehicles "
                          f"in [1, {MAX_DRAWS}]")
    if not isinstance(seed, int) or isinstance(seed, bool):
        raise ParamsError(f"{doc.where(owner, 'seed')}: expected a whole number")
    if "airframes" in d and "gains" in d and ("count" in d["gains"] or "seed" in d["gains"]):
        raise ParamsError(f"{doc.where('gains')}: count and seed belong to airframes: (one "
                          "draw gives a vehicle its physics and its gains)")
    airframes = (_ranges(doc, "airframes", set(AIRFRAME_RANGES), True)
                 if "airframes" in d else {})
    gains = _ranges(doc, "gains", set(FILE_KEYS) | {RATE_LOOP_SCALE}, False) if "gains" in d else {}
    tw = airframes.get("thrust_to_weight")
    if tw is not None and tw[0] < 1.2:
        raise ParamsError(f"{doc.where('airframes', 'thrust_to_weight')}: a vehicle needs a "
                          f"thrust-to-weight ratio of at least 1.2 to hover with margin, got {tw[0]}")
    return AirframeDistribution(count, seed, airframes, gains)
