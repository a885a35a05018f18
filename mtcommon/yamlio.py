"""YAML loading with errors that name the file, the line and the key, within stated bounds: the
one reader both the companion and the SITL use.

Every YAML file either side reads comes through `load_bounded`: at most MAX_BYTES read (a
larger file is refused by its size, before it is parsed), UTF-8 or an error naming the byte,
nesting at most MAX_DEPTH deep, at most MAX_ALIASES aliases and MAX_NODES nodes once every
alias is expanded (an alias bomb is refused from its composed graph, never expanded; a recursive
alias is refused too), and every error, of whatever kind, naming the file.

Two ways to look at a document: `load_located` (a `Located`: the data and the line of every key
path, for hand-written checks) and `read_yaml` + `validated` (the node tree, for pydantic
models). Either way an error is a `FileError` (`ParamsError` is the same class, the name the
SITL's parameter readers use), a ValueError whose message starts with `file:line: key`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import yaml

if TYPE_CHECKING:  # pydantic is loaded by `validated` alone: the SITL's readers do not need it
    from pydantic import BaseModel, ValidationError

MAX_BYTES = 2 * 1024 * 1024  # the largest shipped YAML file is 6 kB (params/mavlink.yaml)
MAX_DEPTH = 32  # nesting levels, the leaves counted, aliases expanded; shipped: 8 at most
MAX_ALIASES = 256  # alias nodes in one document; shipped files have none
MAX_NODES = 200_000  # nodes once every alias is expanded

M = TypeVar("M", bound="BaseModel")


class FileError(ValueError):
    """A file either side reads is wrong (a mission, a parameter, scenario or fault
    description, a grid...); the message starts with `file:line: key`."""


# One error type: the SITL's parameter readers say ParamsError, the companion's FileError; an
# `except` of either catches both.
ParamsError = FileError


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
    """Parse a YAML file within the bounds above; any error is a ParamsError naming the file."""
    p = Path(path)
    data, node = load_bounded(p, ParamsError)
    lines: dict[tuple[str | int, ...], int] = {}
    if node is not None:
        _walk(node, (), lines)
    return Located(p, data, lines)


def load_bounded(path: Path, error: type[ValueError] = FileError) -> tuple[Any, yaml.Node | None]:
    """The document and its node tree (one parse), or `error("FILE[:LINE]: why")`."""
    try:
        with path.open("rb") as f:
            raw = f.read(MAX_BYTES + 1)
    except OSError as exc:
        raise error(f"{path}: cannot read: {exc.strerror or exc}") from None
    if len(raw) > MAX_BYTES:
        raise error(f"{path}: larger than {MAX_BYTES // 1024} KiB: refused unread")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        raise error(f"{path}:{line}: not UTF-8 (byte {exc.start}: {raw[exc.start]:#04x})") from None
    loader = _BoundedLoader(text)
    try:
        node = loader.get_single_node()
        if node is not None:
            _check_expansion(node)
        return loader.construct_document(node) if node is not None else None, node
    except _BoundError as exc:
        raise error(f"{path}:{exc.line}: {exc}") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f"{mark.line + 1}" if mark is not None else "?"
        raise error(f"{path}:{at}: invalid YAML: {getattr(exc, 'problem', None) or exc}") from None
    except Exception as exc:  # e.g. a timestamp such as 2024-13-45: ValueError from datetime
        raise error(f"{path}: invalid YAML: {type(exc).__name__}: {exc}") from None
    finally:
        loader.dispose()


class _BoundError(ValueError):
    def __init__(self, line: int, text: str) -> None:
        super().__init__(text)
        self.line = line


class _BoundedLoader(yaml.SafeLoader):
    """SafeLoader whose composer counts aliases and nesting as it goes: the composer recurses
    once per level, so a deep document is refused at MAX_DEPTH, before Python's own limit."""

    def __init__(self, text: str) -> None:
        super().__init__(text)
        self.aliases = 0
        self.depth = 0

    def compose_node(self, parent: yaml.Node | None, index: int) -> yaml.Node | None:
        if self.check_event(yaml.AliasEvent):
            self.aliases += 1
            if self.aliases > MAX_ALIASES:
                raise _BoundError(self._line(), f"more than {MAX_ALIASES} aliases: refused")
            return super().compose_node(parent, index)
        self.depth += 1
        if self.depth > MAX_DEPTH:
            raise _BoundError(self._line(), f"nested deeper than {MAX_DEPTH} levels: refused")
        try:
            return super().compose_node(parent, index)
        finally:
            self.depth -= 1

    def _line(self) -> int:
        event = self.peek_event()  # type: ignore[no-untyped-call]
        return int(event.start_mark.line) + 1


def _check_expansion(root: yaml.Node) -> None:
    """The size and depth the document would have with every alias expanded, computed on the
    composed graph (each node once, no recursion): over MAX_NODES or MAX_DEPTH is refused, and
    so is an alias inside its own anchor (a cycle)."""
    size: dict[int, int] = {}
    height: dict[int, int] = {}
    on_path: set[int] = set()
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    while stack:
        node, children_done = stack.pop()
        key = id(node)
        kids = _children(node)
        if children_done:
            on_path.discard(key)
            size[key] = 1 + sum(size[id(c)] for c in kids)
            height[key] = 1 + max((height[id(c)] for c in kids), default=0)
            if size[key] > MAX_NODES:
                raise _BoundError(node.start_mark.line + 1,
                             f"more than {MAX_NODES} nodes once aliases are expanded: refused")
            if height[key] > MAX_DEPTH:
                raise _BoundError(node.start_mark.line + 1,
                             f"nested deeper than {MAX_DEPTH} levels once aliases are expanded: "
                             "refused")
            continue
        if key in size:
            continue
        if key in on_path:
            raise _BoundError(node.start_mark.line + 1, "an alias refers to its own anchor: refused")
        on_path.add(key)
        stack.append((node, True))
        for c in kids:
            if id(c) in on_path:
                raise _BoundError(c.start_mark.line + 1, "an alias refers to its own anchor: refused")
            if id(c) not in size:
                stack.append((c, False))


def _children(node: yaml.Node) -> list[yaml.Node]:
    if isinstance(node, yaml.MappingNode):
        return [n for pair in node.value for n in pair]
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    return []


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


def read_yaml(path: str | Path) -> tuple[Any, yaml.Node | None]:
    """The parsed document and its node tree (for line lookups), read within the bounds above
    (size, nesting, aliases); every error names the file, and the line if known."""
    return load_bounded(Path(path), FileError)


def line_of(root: yaml.Node | None, keys: Sequence[str | int]) -> int | None:
    """1-based line of the deepest node on the key path that exists."""
    node, line = root, None if root is None else root.start_mark.line + 1
    for key in keys:
        child = None
        if isinstance(node, yaml.MappingNode):
            for k, v in node.value:
                if k.value == key:
                    child, line = v, k.start_mark.line + 1
                    break
        elif isinstance(node, yaml.SequenceNode) and isinstance(key, int) and key < len(node.value):
            child = node.value[key]
            line = child.start_mark.line + 1
        if child is None:
            break
        node = child
    return line


def locate(path: str | Path, root: yaml.Node | None, keys: Sequence[str | int]) -> str:
    line = line_of(root, keys)
    dotted = ".".join(str(k) for k in keys) or "<document>"
    return f"{path}:{line if line is not None else '?'}: {dotted}"


def first_error(exc: ValidationError) -> tuple[list[str | int], str]:
    """The first of pydantic's errors as (key path, message): its message only, never the
    library's full text with its errors.pydantic.dev links."""
    errors = exc.errors()
    err = errors[0]
    loc = [k for k in err["loc"] if k not in ("waypoint", "hold")]  # union tags
    more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
    return loc, str(err["msg"]).removeprefix("Value error, ") + more


def validated(cls: type[M], data: Any, path: str | Path, root: yaml.Node | None,
              what: str) -> M:
    """`data` checked against the pydantic model `cls`; the first error names file, line, key."""
    from pydantic import ValidationError  # noqa: PLC0415 (see the import above)

    if not isinstance(data, dict):
        raise FileError(f"{path}:1: {what}")
    try:
        return cls.model_validate(data)
    except ValidationError as exc:
        loc, msg = first_error(exc)
        raise FileError(f"{locate(path, root, loc)}: {msg}") from None
