"""Reading YAML files so that an error can name the file, the line and the key path (the
reading itself, bounded, is sitl.yamlio.load_bounded: one implementation for both sides)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any, TypeVar

import yaml
from pydantic import BaseModel, ValidationError

from sitl.yamlio import load_bounded

M = TypeVar("M", bound=BaseModel)


class FileError(ValueError):
    """A file the companion reads is wrong; the message starts with `file:line: key`."""


def read_yaml(path: str | Path) -> tuple[Any, yaml.Node | None]:
    """The parsed document and its node tree (for line lookups), read within the bounds of
    sitl.yamlio (size, nesting, aliases); every error names the file, and the line if known."""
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
    if not isinstance(data, dict):
        raise FileError(f"{path}:1: {what}")
    try:
        return cls.model_validate(data)
    except ValidationError as exc:
        loc, msg = first_error(exc)
        raise FileError(f"{locate(path, root, loc)}: {msg}") from None
