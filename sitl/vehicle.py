"""Vehicle constants from params/vehicles/*.yaml and the quad-X geometry derived from them."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from mtcommon.data import resolve
from mtcommon.yamlio import ParamsError, load_located, quantities

GRAVITY = 9.80665  # m/s^2, standard gravity (PX4 CONSTANTS_ONE_G)

# PX4 quad-X: motor i at bearing BEARING[i] from the nose (FRD body frame), spinning DIRECTION[i]
# (+1 counter-clockwise seen from above). A CCW rotor's drag torque on the body is +z in FRD,
# that is a positive (clockwise-from-above) yaw moment.
_BEARINGS_RAD = (math.pi / 4, -3 * math.pi / 4, -math.pi / 4, 3 * math.pi / 4)
ROTOR_DIRECTION = (1.0, 1.0, -1.0, -1.0)
ROTOR_NAMES = ("front-right", "rear-left", "front-left", "rear-right")

_UNITS = {
    "mass": "kg",
    "inertia_xx": "kg m^2",
    "inertia_yy": "kg m^2",
    "inertia_zz": "kg m^2",
    "arm_length": "m",
    "thrust_coefficient": "N/(rad/s)^2",
    "moment_coefficient": "N m/(rad/s)^2",
    "rotor_speed_max": "rad/s",
    "motor_time_constant_up": "s",
    "motor_time_constant_down": "s",
    "rotor_drag_coefficient": "kg/rad",
    "induced_inflow_coefficient": "kg/rad",
    "parasitic_drag_x": "N/(m/s)^2",
    "parasitic_drag_y": "N/(m/s)^2",
    "parasitic_drag_z": "N/(m/s)^2",
    "battery_cells": "1",
    "battery_capacity": "A h",
}
_POSITIVE = (
    "mass", "inertia_xx", "inertia_yy", "inertia_zz", "arm_length", "thrust_coefficient",
    "moment_coefficient", "rotor_speed_max", "motor_time_constant_up",
    "motor_time_constant_down", "battery_cells", "battery_capacity",
)


Row4 = tuple[float, float, float, float]


class VehicleConst(NamedTuple):
    """What the numba kernels read of a vehicle (SI units, FRD body frame)."""

    mass: float  # kg
    jxx: float  # kg m^2
    jyy: float
    jzz: float
    k_f: float  # N/(rad/s)^2
    k_m: float  # N m/(rad/s)^2
    omega_max: float  # rad/s
    tau_up: float  # s
    tau_down: float  # s
    k_d: float  # kg/rad, horizontal rotor drag per rotor, times rotor speed
    k_z: float  # kg/rad, induced inflow
    c_dx: float  # N/(m/s)^2
    c_dy: float
    c_dz: float
    thrust_max: float  # N per rotor at omega_max
    gravity: float  # m/s^2
    # Tuples, not arrays: values need no reference counting, which threads would contend on.
    rotor_x: tuple[float, float, float, float]  # m, forward
    rotor_y: tuple[float, float, float, float]  # m, right
    rotor_dir: tuple[float, float, float, float]  # +1 CCW seen from above
    mixer: tuple[Row4, Row4, Row4, Row4]  # u = mixer @ [tau_x, tau_y, tau_z (N m), thrust (N)]


@dataclass(frozen=True)
class Vehicle:
    """A quad-X vehicle description, validated."""

    name: str
    description: str
    mass: float
    inertia: tuple[float, float, float]
    arm_length: float
    thrust_coefficient: float
    moment_coefficient: float
    rotor_speed_max: float
    motor_time_constant_up: float
    motor_time_constant_down: float
    rotor_drag_coefficient: float
    induced_inflow_coefficient: float
    parasitic_drag: tuple[float, float, float]
    battery_cells: int
    battery_capacity_ah: float
    source: Path | None = None

    @property
    def thrust_max(self) -> float:
        """Maximum thrust of one rotor, N."""
        return self.thrust_coefficient * self.rotor_speed_max**2

    @property
    def hover_thrust(self) -> float:
        """Fraction of maximum thrust that hovers the fault-free vehicle (PX4 MPC_THR_HOVER)."""
        return self.mass * GRAVITY / (4.0 * self.thrust_max)

    def rotor_positions(self) -> npt.NDArray[np.float64]:
        """(4, 2) rotor positions [forward, right] in m, PX4 motor order."""
        b = np.array(_BEARINGS_RAD)
        return self.arm_length * np.stack([np.cos(b), np.sin(b)], axis=1)

    def allocation(self) -> npt.NDArray[np.float64]:
        """(4, 4) map from rotor thrust fractions u to [tau_x, tau_y, tau_z (N m), thrust (N)]."""
        xy = self.rotor_positions()
        kappa = self.moment_coefficient / self.thrust_coefficient  # m, yaw moment per newton
        t = self.thrust_max
        return np.array(
            [
                -xy[:, 1] * t,  # thrust (up, -z) at +y rolls left: tau_x = -y T
                xy[:, 0] * t,  # at +x pitches nose up: tau_y = x T
                np.array(ROTOR_DIRECTION) * kappa * t,
                np.full(4, t),
            ]
        )

    def const(self) -> VehicleConst:
        xy = self.rotor_positions()
        mixer = np.linalg.inv(self.allocation())
        return VehicleConst(
            mass=self.mass,
            jxx=self.inertia[0],
            jyy=self.inertia[1],
            jzz=self.inertia[2],
            k_f=self.thrust_coefficient,
            k_m=self.moment_coefficient,
            omega_max=self.rotor_speed_max,
            tau_up=self.motor_time_constant_up,
            tau_down=self.motor_time_constant_down,
            k_d=self.rotor_drag_coefficient,
            k_z=self.induced_inflow_coefficient,
            c_dx=self.parasitic_drag[0],
            c_dy=self.parasitic_drag[1],
            c_dz=self.parasitic_drag[2],
            thrust_max=self.thrust_max,
            gravity=GRAVITY,
            rotor_x=_row4(xy[:, 0]),
            rotor_y=_row4(xy[:, 1]),
            rotor_dir=_row4(np.array(ROTOR_DIRECTION)),
            mixer=(_row4(mixer[0]), _row4(mixer[1]), _row4(mixer[2]), _row4(mixer[3])),
        )


def _row4(a: npt.NDArray[np.float64]) -> Row4:
    return (float(a[0]), float(a[1]), float(a[2]), float(a[3]))


def load_vehicle(name_or_path: str | Path = "hummingbird") -> Vehicle:
    """Load and check a vehicle file (a shipped name or a path)."""
    path = resolve("vehicles", name_or_path)
    doc = load_located(path)
    q = quantities(doc, _UNITS)
    for key in _POSITIVE:
        if q[key] <= 0:
            raise ParamsError(f"{doc.where(key, 'value')}: must be positive, got {q[key]}")
    for key in ("rotor_drag_coefficient", "induced_inflow_coefficient",
                "parasitic_drag_x", "parasitic_drag_y", "parasitic_drag_z"):
        if q[key] < 0:
            raise ParamsError(f"{doc.where(key, 'value')}: must not be negative, got {q[key]}")
    vehicle = Vehicle(
        name=str(doc.data.get("name", path.stem)),
        description=str(doc.data.get("description", "")),
        mass=q["mass"],
        inertia=(q["inertia_xx"], q["inertia_yy"], q["inertia_zz"]),
        arm_length=q["arm_length"],
        thrust_coefficient=q["thrust_coefficient"],
        moment_coefficient=q["moment_coefficient"],
        rotor_speed_max=q["rotor_speed_max"],
        motor_time_constant_up=q["motor_time_constant_up"],
        motor_time_constant_down=q["motor_time_constant_down"],
        rotor_drag_coefficient=q["rotor_drag_coefficient"],
        induced_inflow_coefficient=q["induced_inflow_coefficient"],
        parasitic_drag=(q["parasitic_drag_x"], q["parasitic_drag_y"], q["parasitic_drag_z"]),
        battery_cells=round(q["battery_cells"]),
        battery_capacity_ah=q["battery_capacity"],
        source=path,
    )
    if vehicle.hover_thrust >= 0.9:
        raise ParamsError(
            f"{path}: the vehicle cannot hover with margin: hover needs "
            f"{vehicle.hover_thrust:.0%} of maximum thrust (mass vs thrust_coefficient, rotor_speed_max)"
        )
    return vehicle
