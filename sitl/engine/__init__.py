"""The one physics and flight-controller implementation, compiled with numba, N vehicles at once."""

from pathlib import Path

from sitl.engine.numba_cache import drop_stale

drop_stale(Path(__file__).parent)  # before any kernel compiles or loads from the cache

from sitl.engine.core import Engine, SimState  # noqa: E402

__all__ = ["Engine", "SimState"]
