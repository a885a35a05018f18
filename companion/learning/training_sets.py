"""Training references from files (missions/training/*.yaml): the paper's goals and line sets,
and a broad random distribution of minimum-jerk paths and slaloms with correction-like
perturbations of the setpoint."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from companion.trajectory import Trajectory, through
from mtcommon.yamlio import Located, ParamsError, load_located

Array = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Perturbation:
    """A smooth random offset δ(t) of the setpoint, zero at t = 0: Σ A (sin(ωt + φ) - sin φ)."""

    amplitude: Array  # (C, 3) m
    omega: Array  # (C, 3) rad/s
    phase: Array  # (C, 3) rad

    def offset(self, t: Array) -> tuple[Array, Array]:
        """δ(t) (m) and δ'(t) (m/s) at times t: each (T, 3)."""
        arg = self.omega[None] * t[:, None, None] + self.phase[None]
        d = (self.amplitude[None] * (np.sin(arg) - np.sin(self.phase)[None])).sum(axis=1)
        dd = (self.amplitude[None] * self.omega[None] * np.cos(arg)).sum(axis=1)
        return d, dd


@dataclass(frozen=True)
class FlightPlan:
    trajectory: Trajectory
    start_velocity: Array  # m/s, the vehicle is already moving at the start
    hold_s: float  # s flown at the goal after the trajectory ends
    perturbation: Perturbation | None = None

    @property
    def duration(self) -> float:
        return self.trajectory.duration + self.hold_s


def _vec3(doc: Located, value: Any, *where: str | int) -> Array:
    a = np.asarray(value, dtype=float) if isinstance(value, list) else None
    if a is None or a.shape != (3,) or not np.isfinite(a).all():
        raise ParamsError(f"{doc.where(*where)}: expected [north, east, down] in metres")
    return a


def _range(doc: Located, value: Any, *where: str | int) -> tuple[float, float]:
    if (not isinstance(value, list) or len(value) != 2
            or not all(isinstance(v, int | float) for v in value) or value[0] > value[1]):
        raise ParamsError(f"{doc.where(*where)}: expected a range [low, high]")
    return float(value[0]), float(value[1])


def _numbers(doc: Located, value: Any, *where: str | int) -> list[float]:
    if not isinstance(value, list) or not value or not all(isinstance(v, int | float) for v in value):
        raise ParamsError(f"{doc.where(*where)}: expected a list of numbers")
    return [float(v) for v in value]


def _positive(doc: Located, value: Any, *where: str | int) -> float:
    if not isinstance(value, int | float) or not value > 0:
        raise ParamsError(f"{doc.where(*where)}: expected a positive number, got {value!r}")
    return float(value)


class TrajectorySet:
    """A file of training references; `plans(rng)` yields the flights of one task."""

    def __init__(self, path: str | Path) -> None:
        self.doc = load_located(path)
        d = self.doc.data
        if not isinstance(d, dict) or d.get("kind") not in ("goals", "line", "random"):
            raise ParamsError(f"{self.doc.where('kind')}: kind must be goals, line or random")
        self.name = str(d.get("name", Path(path).stem))
        self.kind = str(d["kind"])
        self.hold_s = float(d.get("hold_s", 1.0))
        self.plans(np.random.default_rng(0))  # validates the whole file now, not mid-generation

    def plans(self, rng: np.random.Generator) -> list[FlightPlan]:
        doc, d = self.doc, self.doc.data
        if self.kind == "goals":
            start = _vec3(doc, d.get("start"), "start")
            avg = _positive(doc, d.get("average_speed"), "average_speed")
            out = []
            for i, g in enumerate(d.get("goals") or []):
                goal = _vec3(doc, g, "goals", i)
                dist = float(np.linalg.norm(goal - start))
                direction = (goal - start) / dist
                for s0 in _numbers(doc, d.get("initial_speeds"), "initial_speeds"):
                    for s1 in _numbers(doc, d.get("final_speeds"), "final_speeds"):
                        traj = through([start, goal], durations=[dist / avg],
                                       start_velocity=s0 * direction, end_velocity=s1 * direction)
                        out.append(FlightPlan(traj, s0 * direction, self.hold_s))
            if not out:
                raise ParamsError(f"{doc.where('goals')}: no goals")
            return out
        if self.kind == "line":
            start, end = _vec3(doc, d.get("start"), "start"), _vec3(doc, d.get("end"), "end")
            return [FlightPlan(through([start, end], speeds=[s]), np.zeros(3), self.hold_s)
                    for s in _numbers(doc, d.get("average_speeds"), "average_speeds")]
        return [self._random_plan(rng) for _ in range(self.flights_per_task)]

    @property
    def flights_per_task(self) -> int:
        n = self.doc.data.get("flights_per_task", 1)
        if not isinstance(n, int) or n < 1:
            raise ParamsError(f"{self.doc.where('flights_per_task')}: expected a whole number >= 1")
        return n

    def _random_plan(self, rng: np.random.Generator) -> FlightPlan:
        doc, d = self.doc, self.doc.data
        box = d.get("box") or {}
        lo = np.array([_range(doc, box.get(k), "box", k)[0] for k in ("north", "east", "down")])
        hi = np.array([_range(doc, box.get(k), "box", k)[1] for k in ("north", "east", "down")])
        speed = rng.uniform(*_range(doc, d.get("average_speed"), "average_speed"))
        start = rng.uniform(lo, hi)
        if rng.uniform() < float(d.get("slalom_probability", 0.0)):
            s = d.get("slalom") or {}
            length = rng.uniform(*_range(doc, s.get("length"), "slalom", "length"))
            amp = rng.uniform(*_range(doc, s.get("amplitude"), "slalom", "amplitude"))
            lo_g, hi_g = _range(doc, s.get("gates"), "slalom", "gates")
            gates = int(rng.integers(int(lo_g), int(hi_g) + 1))
            heading = rng.uniform(0.0, 2 * math.pi)
            along = np.array([math.cos(heading), math.sin(heading), 0.0])
            side = np.array([-along[1], along[0], 0.0])
            pts = [start + along * length * i / (gates + 1)
                   + side * (0.0 if i in (0, gates + 1) else amp * (-1) ** i)
                   for i in range(gates + 2)]
        else:
            lo_n, hi_n = _range(doc, d.get("waypoints"), "waypoints")
            n = int(rng.integers(int(lo_n), int(hi_n) + 1))
            seg = _range(doc, d.get("segment_length"), "segment_length")
            pts = [start]
            for _ in range(n):
                direction = rng.normal(size=3) * [1.0, 1.0, 0.3]
                step = direction / np.linalg.norm(direction) * rng.uniform(*seg)
                pts.append(np.clip(pts[-1] + step, lo, hi))
            pts = [p for i, p in enumerate(pts) if i == 0 or np.linalg.norm(p - pts[i - 1]) > 0.2]
            if len(pts) < 2:
                pts.append(np.clip(start + [1.0, 0.0, 0.0], lo, hi))
        traj = through(np.array(pts), speeds=speed)
        return FlightPlan(traj, np.zeros(3), self.hold_s, self._perturbation(rng))

    def _perturbation(self, rng: np.random.Generator) -> Perturbation | None:
        doc = self.doc
        p = doc.data.get("perturbation")
        if not p or rng.uniform() >= float(p.get("probability", 0.0)):
            return None
        amp = rng.uniform(*_range(doc, p.get("amplitude_m"), "perturbation", "amplitude_m"))
        f_lo, f_hi = _range(doc, p.get("frequency_hz"), "perturbation", "frequency_hz")
        n = 3
        weights = rng.uniform(0.3, 1.0, (n, 3))
        weights /= weights.sum(axis=0, keepdims=True)
        amplitude = amp * weights * np.array([1.0, 1.0, 1.0 / 3.0])  # |δ| <= 2 amp per axis
        return Perturbation(amplitude, 2 * math.pi * rng.uniform(f_lo, f_hi, (n, 3)),
                            rng.uniform(0.0, 2 * math.pi, (n, 3)))
