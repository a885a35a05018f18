"""Reading what arrives from outside within stated bounds: JSON by size and nesting depth,
zip archives (.npz) by their members' sizes, checked before anything is decoded.

Python's json recurses once per nesting level (a deep document raises RecursionError from
inside the decoder, and a hook such as object_pairs_hook runs only after the recursion), so
the depth is measured first by a scan over the bytes that skips strings, with no recursion.
A zip's central directory states every member's compressed and uncompressed size: a member
that would inflate past a cap, or by more than a ratio no real array reaches, is refused
before a byte of it is inflated.
"""

from __future__ import annotations

import json
import re
import zipfile
from pathlib import Path
from typing import Any

import numpy as np


class BoundError(ValueError):
    """Input over a stated bound, or not what it claims to be; the message says which."""


_STRING = re.compile(rb'"(?:[^"\\]|\\.)*"', re.DOTALL)
_OPEN, _CLOSE = np.frombuffer(b"[{", np.uint8), np.frombuffer(b"]}", np.uint8)


def json_depth(data: bytes | bytearray) -> int:
    """The deepest nesting of arrays and objects in JSON text, brackets inside strings
    ignored (an unterminated string's brackets count: such text is refused either way)."""
    b = np.frombuffer(_STRING.sub(b"", data), np.uint8)
    steps = np.isin(b, _OPEN).astype(np.int64) - np.isin(b, _CLOSE).astype(np.int64)
    return int(np.cumsum(steps).max(initial=0))


def loads(data: bytes | bytearray, what: str, *, max_bytes: int, max_depth: int) -> Any:
    """JSON from bytes, refused (BoundError naming `what`) if over max_bytes, nested deeper
    than max_depth, not UTF-8 or not JSON."""
    if len(data) > max_bytes:
        raise BoundError(f"{what}: {len(data)} bytes, over the {max_bytes}-byte bound")
    depth = json_depth(data)
    if depth > max_depth:
        raise BoundError(f"{what}: nested {depth} levels deep, over the bound of {max_depth}")
    try:
        return json.loads(data.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise BoundError(f"{what}: not UTF-8 (byte {exc.start})") from None
    except ValueError as exc:  # json.JSONDecodeError, and int() of a 5,000-digit number
        raise BoundError(f"{what}: not valid JSON: {exc}") from None


def read_json(path: Path, *, max_bytes: int, max_depth: int) -> Any:
    """A JSON file, read no further than max_bytes + 1 (a larger one is refused unread)."""
    try:
        with path.open("rb") as f:
            data = f.read(max_bytes + 1)
    except OSError as exc:
        raise BoundError(f"{path}: cannot read: {exc.strerror or exc}") from None
    return loads(data, str(path), max_bytes=max_bytes, max_depth=max_depth)


def check_zip(path: Path, *, max_total_bytes: int, max_ratio: float, max_members: int,
              ratio_from_bytes: int = 1 << 20) -> None:
    """Refuse a zip (an .npz) whose members would inflate past max_total_bytes together, or any
    member over ratio_from_bytes inflating by more than max_ratio, from its directory alone.
    (The sizes are the archive's own claims; zipfile stops reading a member at its stated size
    and checks its CRC, so a member cannot inflate past what it claims unnoticed.)"""
    try:
        with zipfile.ZipFile(path) as z:
            members = z.infolist()
    except (OSError, zipfile.BadZipFile, ValueError) as exc:
        raise BoundError(f"{path}: cannot read as a zip/npz archive: {exc}") from None
    if len(members) > max_members:
        raise BoundError(f"{path}: {len(members)} members, over the bound of {max_members}")
    total = 0
    for m in members:
        total += m.file_size
        if total > max_total_bytes:
            raise BoundError(f"{path}: members inflate to over {max_total_bytes} bytes "
                             f"({m.filename}: {m.file_size} bytes): refused before decompressing")
        ratio = m.file_size / max(m.compress_size, 1)
        if m.file_size > ratio_from_bytes and ratio > max_ratio:
            raise BoundError(f"{path}: member {m.filename} inflates {ratio:.0f}-fold "
                             f"({m.compress_size} -> {m.file_size} bytes), over the bound of "
                             f"{max_ratio:g}: refused before decompressing")
