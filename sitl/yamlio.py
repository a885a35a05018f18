"""YAML loading with errors that name the file, the line and the key."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml


class ParamsError(ValueError):
    """A parameter, scenario or fault description is wrong; the message says where."""


@dataclass(frozen=True)
class Located:
    """A YAML document and the line of every key path in it (1-based)."""

    path: Path
    data: Any
    lines: Mapping[tuple[str | int, ...], int]

    def where(self, *keys: str | int) -> str:
        """`file:line: key.path` for an error message."""
        line = None
        for n in range(len(keys), -1, -1):
            line = self.lines.get(tuple(keys[:n]))
            if line is not None:
                break
        dotted = ".".join(str(k) for k in keys) or "<document>"
        return f"{self.path}:{line if line is not None else '?'}: {dotted}"

    def mapping(self, *required: str) -> dict[str, Any]:
        """The document as a mapping that has every `required` key, or ParamsError."""
        if not isinstance(self.data, dict):
            raise ParamsError(f"{self.where()}: expected a mapping")
        for key in required:
            if key not in self.data:
                raise ParamsError(f"{self.path}: missing key {key!r}")
        return self.data


def _walk(node: yaml.Node, prefix: tuple[str | int, ...], out: dict[tuple[str | int, ...], int]) -> None:
    out[prefix] = node.start_mark.line + 1
    if isinstance(node, yaml.MappingNode):
        for key_node, value_node in node.value:
            key = key_node.value
            out[(*prefix, key)] = key_node.start_mark.line + 1
            _walk(value_node, (*prefix, key), out)
            out[(*prefix, key)] = key_node.start_mark.line + 1
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            _walk(item, (*prefix, i), out)


def load_located(path: str | Path) -> Located:
    """Parse a YAML file; a syntax error becomes a ParamsError with its line."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ParamsError(f"{p}: cannot read: {exc.strerror or exc}") from exc
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = f"{mark.line + 1}" if mark is not None else "?"
        raise ParamsError(f"{p}:{line}: invalid YAML: {getattr(exc, 'problem', exc)}") from exc
    lines: dict[tuple[str | int, ...], int] = {}
    if node is not None:
        _walk(node, (), lines)
    return Located(p, data, lines)


def quantities(doc: Located, expected_units: Mapping[str, str]) -> dict[str, float]:
    """Read `key: {value, unit, source}` entries, checking every expected key and its unit."""
    if not isinstance(doc.data, dict):
        raise ParamsError(f"{doc.where()}: expected a mapping of named quantities")
    out: dict[str, float] = {}
    for key, unit in expected_units.items():
        if key not in doc.data:
            raise ParamsError(f"{doc.path}: missing key {key!r} (unit {unit})")
        entry = doc.data[key]
        if not isinstance(entry, dict) or not {"value", "unit", "source"} <= entry.keys():
            raise ParamsError(f"{doc.where(key)}: expected {{value, unit, source}}, got {entry!r}")
        if str(entry["unit"]) != unit:
            raise ParamsError(f"{doc.where(key, 'unit')}: unit is {entry['unit']!r}, expected {unit!r}")
        value = entry["value"]
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ParamsError(f"{doc.where(key, 'value')}: expected a number, got {value!r}")
        if not math.isfinite(value):
            raise ParamsError(f"{doc.where(key, 'value')}: must be finite, got {value!r}")
        out[key] = float(value)
    known = set(expected_units) | {"name", "description"}
    unknown = sorted(set(doc.data) - known)
    if unknown:
        raise ParamsError(f"{doc.where(unknown[0])}: unknown key {unknown[0]!r}")
    return out
