"""numba's on-disk cache made safe to edit against.

`@njit(cache=True)` keys a compiled kernel on its own source file's time stamp only: the batch
kernel (kernel.advance_rows) inlines the controller and the physics from fc.py and physics.py,
so after an edit to those it would go on running the old compiled code until kernel.py itself
changed (measured while the controller was cut into stages). The engine's sources are hashed
together here, before any kernel compiles; when the hash differs from the one the cache was
made with, this package's cached kernels are dropped and numba compiles afresh. The column
layout (sitl/layout.py) is hashed with them: its constants are folded into the compiled code.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from pathlib import Path

STAMP = "numba-sources.sha256"


def sources_digest(package: Path, also: Sequence[Path] = ()) -> str:
    h = hashlib.sha256()
    for path in [*sorted(package.glob("*.py")), *also]:
        h.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()


def drop_stale(package: Path, also: Sequence[Path] = ()) -> bool:
    """Remove `package`'s cached kernels if its sources, or the files `also` (modules its kernels
    fold constants from), changed since they were compiled; True if it dropped them. A read-only
    install (numba then caches elsewhere) is left alone."""
    cache = package / "__pycache__"
    digest = sources_digest(package, also)
    try:
        if (cache / STAMP).read_text() == digest:
            return False
    except OSError:
        pass
    try:
        for f in cache.glob("*.nb[ic]"):
            f.unlink(missing_ok=True)
        cache.mkdir(exist_ok=True)
        (cache / STAMP).write_text(digest)
    except OSError:
        return False
    return True
