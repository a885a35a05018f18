"""The MAVLink parameter table: PX4 names and types, ranges, read-only entries, change hooks."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

from mtcommon.data import params_dir
from mtcommon.yamlio import ParamsError, load_located
from sitl.mavlink.codec import MAV_PARAM_TYPE_INT32, MAV_PARAM_TYPE_REAL32


@dataclass(frozen=True)
class ParamSpec:
    name: str
    param_type: int  # MAV_PARAM_TYPE_INT32 or MAV_PARAM_TYPE_REAL32
    default: float
    minimum: float
    maximum: float
    unit: str
    description: str
    readonly: bool = False


class ParamTable:
    """Ordered parameters (the order gives param_index) with validated writes."""

    def __init__(self, specs: list[ParamSpec]) -> None:
        self._specs = {s.name: s for s in specs}
        self._order = [s.name for s in specs]
        self._values = {s.name: s.default for s in specs}
        self._hooks: dict[str, Callable[[float], None]] = {}

    def __len__(self) -> int:
        return len(self._order)

    def __iter__(self) -> Iterator[str]:
        return iter(self._order)

    def __contains__(self, name: object) -> bool:
        return name in self._specs

    def spec(self, name: str) -> ParamSpec:
        return self._specs[name]

    def index(self, name: str) -> int:
        return self._order.index(name)

    def name_at(self, index: int) -> str | None:
        return self._order[index] if 0 <= index < len(self._order) else None

    def __getitem__(self, name: str) -> float:
        return self._values[name]

    def on_change(self, name: str, hook: Callable[[float], None]) -> None:
        """Call hook(new_value) after every accepted change of `name`."""
        self._hooks[name] = hook

    def check(self, name: str, value: float) -> str | None:
        """Why a write would be refused, or None if it is fine."""
        spec = self._specs.get(name)
        if spec is None:
            return f"unknown parameter {name}"
        if spec.readonly:
            return f"{name} is read-only"
        if not math.isfinite(value):
            return f"{name}: {value} is not finite"
        if spec.param_type == MAV_PARAM_TYPE_INT32 and value != int(value):
            return f"{name} is an integer, got {value}"
        if not spec.minimum <= value <= spec.maximum:
            return f"{name}={value:g} outside [{spec.minimum:g}, {spec.maximum:g}]"
        return None

    def set(self, name: str, value: float) -> str | None:
        """Write a value; returns the reason for a refusal (the table is unchanged then)."""
        reason = self.check(name, value)
        if reason is not None:
            return reason
        self._values[name] = float(value)
        hook = self._hooks.get(name)
        if hook is not None:
            hook(float(value))
        return None

    def force(self, name: str, value: float) -> None:
        """Set a value from inside the emulator (start-up configuration, read-only entries)."""
        self._values[name] = float(value)


_TYPES = {"float": MAV_PARAM_TYPE_REAL32, "int": MAV_PARAM_TYPE_INT32}


def load_param_table(path: str | Path | None = None) -> ParamTable:
    """Read params/mavlink.yaml (or another file of that shape)."""
    doc = load_located(path if path is not None else params_dir() / "mavlink.yaml")
    if not isinstance(doc.data, dict):
        raise ParamsError(f"{doc.where()}: expected a mapping of parameter names")
    specs = []
    for name, entry in doc.data.items():
        if not isinstance(name, str) or not 1 <= len(name) <= 16:
            raise ParamsError(f"{doc.where(name)}: parameter names have 1 to 16 characters")
        if not isinstance(entry, dict):
            raise ParamsError(f"{doc.where(name)}: expected {{type, default, min, max, ...}}")
        try:
            spec = ParamSpec(name, _TYPES[entry["type"]], float(entry["default"]),
                             float(entry["min"]), float(entry["max"]), str(entry.get("unit", "")),
                             str(entry.get("description", "")), bool(entry.get("readonly", False)))
        except KeyError as exc:
            raise ParamsError(f"{doc.where(name)}: missing or unknown {exc.args[0]!r}") from None
        except (TypeError, ValueError) as exc:
            raise ParamsError(f"{doc.where(name)}: {exc}") from None
        if not spec.minimum <= spec.default <= spec.maximum:
            raise ParamsError(f"{doc.where(name, 'default')}: default outside [min, max]")
        specs.append(spec)
    return ParamTable(specs)
