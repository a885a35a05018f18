"""PX4-compatible quadrotor flight-controller emulator with injectable faults.

`sitl.batch` is the vectorized Python API used offline; `sitl.mavlink` serves the same engine
over MAVLink 2 as a PX4 SITL instance would.
"""

__version__ = "0.1.0"
