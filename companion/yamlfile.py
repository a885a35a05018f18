"""Reading YAML files so that an error can name the file, the line and the key path."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any, TypeVar

import yaml
from pydantic import BaseModel, ValidationError

M = TypeVar("M", bound=BaseModel)


class FileError(ValueError):
    """A file the companion reads is wrong; the message starts with `file:line: key`."""


def read_yaml(path: str | Path) -> tuple[Any, yaml.Node | None]:
    """The parsed document and its node tree (for line lookups); syntax errors name the line."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise FileError(f"{p}: cannot read: {exc.strerror or exc}") from None
    try:
        return yaml.safe_load(text), yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"{mark.line + 1}" if mark is not None else "?"
        raise FileError(f"{p}:{where}: invalid YAML: {getattr(exc, 'problem', exc)}") from None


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


def validated(cls: type[M], data: Any, path: str | Path, root: yaml.Node | None,
              what: str) -> M:
    """`data` checked against the pydantic model `cls`; the first error names file, line, key."""
    if not isinstance(data, dict):
        raise FileError(f"{path}:1: {what}")
    try:
        return cls.model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        loc = [k for k in err["loc"] if k not in ("waypoint", "hold")]  # union tags
        more = f" (and {len(exc.errors()) - 1} more)" if len(exc.errors()) > 1 else ""
        msg = str(err["msg"]).removeprefix("Value error, ")
        raise FileError(f"{locate(path, root, loc)}: {msg}{more}") from None
