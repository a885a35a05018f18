"""Local NED -> WGS-84 around the local origin (flat earth: metres of error only beyond ~10 km)."""

from __future__ import annotations

import math

EARTH_RADIUS_M = 6_371_000.0


def ned_to_global(x: float, y: float, z: float, lat0_deg: float, lon0_deg: float,
                  alt0_m: float) -> tuple[float, float, float]:
    """(north, east, down) m -> (latitude deg, longitude deg, altitude m AMSL)."""
    lat = lat0_deg + math.degrees(x / EARTH_RADIUS_M)
    lon = lon0_deg + math.degrees(y / (EARTH_RADIUS_M * math.cos(math.radians(lat0_deg))))
    return lat, lon, alt0_m - z

