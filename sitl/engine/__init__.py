"""The one physics and flight-controller implementation, compiled with numba, N vehicles at once."""

from pathlib import Path

from sitl.engine.numba_cache import drop_stale

ENGINE_DIR = Path(__file__).parent
LAYOUT = ENGINE_DIR.parent / "layout.py"  # its column constants are folded into the kernels
drop_stale(ENGINE_DIR, also=(LAYOUT,))  # before any kernel compiles or loads from the cache

from sitl.engine.core import Engine, SimState  # noqa: E402

__all__ = ["ENGINE_DIR", "LAYOUT", "Engine", "SimState"]
