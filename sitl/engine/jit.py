"""How the engine's stepping functions are compiled: numba, cached, without reference counting.

numba counts references to every array a compiled function receives: an atomic increment when
the function takes it and a decrement when it lets go, and its pruning pass removes those pairs
only in straight-line code. The stepping functions run once a vehicle and physics step, take
five or six arrays each and branch, so the atomics stayed: measured 2026-12-18 on the 2-core
machine, the estimate's `sense` took 126 ns a call with them and 46 ns without, and a batch of
1,000 vehicles flew 15 % more vehicle-seconds a second on the truth. The arrays are owned by the
engine's Python objects for as long as any kernel runs and no stepping function makes, keeps or
returns one, so nothing needs counting (numba refuses to compile one that makes an array
without it: a TypingError, not a leak). `_nrt` is numba's own switch for it (numba 0.68).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar, cast

from numba import njit

F = TypeVar("F", bound=Callable[..., Any])
_UNCOUNTED: dict[str, Any] = {"cache": True, "_nrt": False}


def stepping(fn: F) -> F:
    """A function called every physics step: compiled once, cached, no reference counting."""
    return cast(F, njit(**_UNCOUNTED)(fn))


def stepping_nogil(fn: F) -> F:
    """As `stepping`, and releasing the GIL: the entry the engine's threads run row blocks in."""
    return cast(F, njit(nogil=True, **_UNCOUNTED)(fn))
