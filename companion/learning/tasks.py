"""Training tasks (one per fault set) from a dataset spec: listed, or drawn from a distribution."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from mtcommon.yamlio import Located, ParamsError
from sitl.faults import AttitudeBias, Fault, ThrustLoss, Wind, fault_from_mapping

FAMILIES = ("nominal", "thrust_loss", "attitude_bias", "thrust_and_bias", "wind")


@dataclass(frozen=True)
class Task:
    name: str
    faults: tuple[Fault, ...]

    def describe(self) -> list[dict[str, Any]]:
        return [{"kind": f.kind, **asdict(f)} for f in self.faults]


def listed_tasks(doc: Located) -> list[Task]:
    tasks = []
    for i, entry in enumerate(doc.data.get("tasks") or []):
        if not isinstance(entry, dict) or "name" not in entry:
            raise ParamsError(f"{doc.where('tasks', i)}: expected {{name, faults}}")
        faults = entry.get("faults") or []
        if not isinstance(faults, list):
            raise ParamsError(f"{doc.where('tasks', i, 'faults')}: expected a list")
        built = tuple(fault_from_mapping(f, doc.where("tasks", i, "faults", j))
                      for j, f in enumerate(faults))
        tasks.append(Task(str(entry["name"]), built))
    return tasks


def _excluded(fault: Fault, rules: list[tuple[Fault, float]]) -> bool:
    for rule, tol in rules:
        if (isinstance(fault, ThrustLoss) and isinstance(rule, ThrustLoss)
                and fault.rotor == rule.rotor and abs(fault.efficiency - rule.efficiency) < tol):
            return True
        if (isinstance(fault, AttitudeBias) and isinstance(rule, AttitudeBias)
                and abs(fault.roll_rad - rule.roll_rad) < tol):  # whatever the pitch bias
            return True
    return False


def random_tasks(doc: Located) -> list[Task]:
    """`random_tasks:` a mixture of fault families, seeded, with exclusions around test faults."""
    spec = doc.data["random_tasks"]
    where = ("random_tasks",)
    count = spec.get("count")
    if not isinstance(count, int) or count < 1:
        raise ParamsError(f"{doc.where(*where, 'count')}: expected a whole number >= 1")
    mixture = spec.get("mixture") or {}
    unknown = sorted(set(mixture) - set(FAMILIES))
    if unknown or not mixture:
        raise ParamsError(f"{doc.where(*where, 'mixture')}: families are {', '.join(FAMILIES)}")
    names = list(mixture)
    weights = np.array([float(mixture[n]) for n in names])
    weights = weights / weights.sum()
    rules = []
    for i, entry in enumerate(spec.get("exclude") or []):
        rule = dict(entry)
        tol = float(rule.pop("tolerance", 0.0))
        rules.append((fault_from_mapping(rule, doc.where(*where, "exclude", i)), tol))
    rng = np.random.default_rng(int(spec.get("seed", 0)))

    def rng_in(key: str, field: str) -> float:
        lo, hi = (spec.get(key) or {}).get(field, [0.0, 0.0])
        return float(rng.uniform(lo, hi))

    def timing() -> dict[str, float]:
        on = spec.get("onset") or {}
        if rng.uniform() >= float(on.get("probability", 0.0)):
            return {}
        t: dict[str, float] = {"onset_s": float(rng.uniform(*on.get("onset_s", [0.0, 0.0])))}
        if rng.uniform() < float(on.get("ramp_probability", 0.0)):
            t["ramp_s"] = float(rng.uniform(*on.get("ramp_s", [0.0, 0.0])))
        return t

    def thrust() -> Fault:
        props = (spec.get("thrust_loss") or {}).get("paper_propellers", [1, 2, 3])
        return ThrustLoss.paper(int(rng.choice(props)), rng_in("thrust_loss", "efficiency"),
                                **timing())

    def bias() -> Fault:
        return AttitudeBias(roll_rad=rng_in("attitude_bias", "roll_rad"),
                            pitch_rad=rng_in("attitude_bias", "pitch_rad"), **timing())

    def wind() -> Fault:
        speed, heading = rng_in("wind", "speed_m_s"), float(rng.uniform(0, 2 * math.pi))
        return Wind(north_m_s=speed * math.cos(heading), east_m_s=speed * math.sin(heading),
                    gust_m_s=rng_in("wind", "gust_m_s"), seed=int(rng.integers(1 << 30)))

    draw: dict[str, Callable[[], tuple[Fault, ...]]] = {
            "nominal": lambda: (), "thrust_loss": lambda: (thrust(),),
            "attitude_bias": lambda: (bias(),), "thrust_and_bias": lambda: (thrust(), bias()),
            "wind": lambda: (wind(),)}
    tasks: list[Task] = []
    attempts = 0
    while len(tasks) < count:
        attempts += 1
        if attempts > 100 * count:
            raise ParamsError(f"{doc.where(*where, 'exclude')}: exclusions reject nearly every draw")
        family = names[int(rng.choice(len(names), p=weights))]
        faults = draw[family]()
        if any(_excluded(f, rules) for f in faults):
            continue
        tasks.append(Task(f"{family}-{len(tasks):03d}", faults))
    return tasks
