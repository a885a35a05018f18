"""Test scenarios (params/eval/scenarios.yaml): a mission flown under held-out faults."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from companion.mission import Mission, load_mission
from mtcommon.data import data_path, params_dir
from mtcommon.yamlio import FileError, locate, read_yaml
from sitl.faults import Fault, fault_from_mapping


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    mission: Mission
    faults: tuple[Fault, ...]
    family: str
    correct_z: bool = True


def load_scenarios(path: str | Path | None = None, names: list[str] | None = None) -> list[Scenario]:
    p = Path(path) if path is not None else params_dir() / "eval" / "scenarios.yaml"
    data, root = read_yaml(p)
    entries = data.get("scenarios") if isinstance(data, dict) else None
    if not isinstance(entries, list) or not entries:
        raise FileError(f"{p}:1: expected `scenarios:` with a list of scenarios")
    out = []
    for i, e in enumerate(entries):
        where: list[str | int] = ["scenarios", i]
        if not isinstance(e, dict) or not {"name", "mission", "faults"} <= e.keys():
            raise FileError(f"{locate(p, root, where)}: needs name, mission and faults")
        # `missions/NAME.yaml` (where the locator finds the shipped missions), or any path
        mission = load_mission(data_path(e["mission"]))
        faults = tuple(fault_from_mapping(f, locate(p, root, [*where, "faults", j]))
                       for j, f in enumerate(e["faults"] or []))
        out.append(Scenario(str(e["name"]), str(e.get("description", "")), mission, faults,
                            str(e.get("family", "other")), bool(e.get("correct_z", True))))
    if names is not None:
        known = {s.name for s in out}
        missing = [n for n in names if n not in known]
        if missing:
            raise FileError(f"{p}: no scenario named {', '.join(missing)} "
                            f"(known: {', '.join(sorted(known))})")
        out = [s for s in out if s.name in names]
    return out
