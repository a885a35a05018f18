"""The one physics and flight-controller implementation, compiled with numba, N vehicles at once."""

from sitl.engine.core import Engine, SimState

__all__ = ["Engine", "SimState"]
