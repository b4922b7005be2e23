"""Geodetic datum <-> NED fleet frame (local tangent plane, WGS84 radii at the datum).

Accurate to well under a millimetre over the few hundred metres a formation spans.
"""

from __future__ import annotations

import math
from typing import NamedTuple

WGS84_A_M = 6378137.0
WGS84_F = 1.0 / 298.257223563
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)


class Datum(NamedTuple):
    """Origin of the NED fleet frame."""

    lat_deg: float
    lon_deg: float
    alt_m: float = 0.0


def _radii(lat_deg: float) -> tuple[float, float]:
    """(meridian, prime-vertical) radii of curvature at a latitude."""
    s = math.sin(math.radians(lat_deg))
    w = 1.0 - WGS84_E2 * s * s
    return WGS84_A_M * (1.0 - WGS84_E2) / w**1.5, WGS84_A_M / math.sqrt(w)


def ned_to_geodetic(north_m: float, east_m: float, datum: Datum) -> tuple[float, float]:
    """(lat_deg, lon_deg) of a point north_m, east_m from the datum."""
    r_m, r_n = _radii(datum.lat_deg)
    lat = datum.lat_deg + math.degrees(north_m / r_m)
    lon = datum.lon_deg + math.degrees(east_m / (r_n * math.cos(math.radians(datum.lat_deg))))
    return lat, lon


def geodetic_to_ned(lat_deg: float, lon_deg: float, datum: Datum) -> tuple[float, float]:
    """(north_m, east_m) of a geodetic point about the datum."""
    r_m, r_n = _radii(datum.lat_deg)
    north = math.radians(lat_deg - datum.lat_deg) * r_m
    east = math.radians(lon_deg - datum.lon_deg) * r_n * math.cos(math.radians(datum.lat_deg))
    return north, east
