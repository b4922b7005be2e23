"""Geodetic datum <-> NED fleet frame: the exact WGS84 local tangent plane.

North and east are the tangent-plane (ENU/NED) coordinates of the point about the datum, as an
autopilot's LOCAL_POSITION_NED reports them; a point given by north and east lies on the plane
(down = 0). A round trip agrees to 1 um at 100 m and 1.6 mm at 5 km (the return leg takes
the point at the datum's height, which the plane leaves by d^2 / 2R).

The arithmetic is pymap3d's (geodetic -> ECEF -> the datum's rotated frame and back), done on
scalars with the datum's ECEF position and rotation computed once per datum: every companion
converts its own position at its telemetry rate, and pymap3d's general array path costs about
0.1 ms a call where this costs a few microseconds. The return leg, ECEF -> geodetic, is
Heikkinen's closed form (1982; Zhu 1994), exact to well under a micrometre at sea level. The
tests hold both directions to pymap3d within 1e-11 degrees and 1 um.
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import NamedTuple

#: WGS84 semi-major axis and flattening
WGS84_A_M = 6378137.0
WGS84_F = 1.0 / 298.257223563
_B = WGS84_A_M * (1.0 - WGS84_F)
_E2 = WGS84_F * (2.0 - WGS84_F)  # first eccentricity squared
_EP2 = (WGS84_A_M**2 - _B**2) / _B**2  # second eccentricity squared


class Datum(NamedTuple):
    """Origin of the NED fleet frame."""

    lat_deg: float
    lon_deg: float
    alt_m: float = 0.0


def geodetic_to_ecef(lat_rad: float, lon_rad: float, alt_m: float) -> tuple[float, float, float]:
    """WGS84 geodetic -> Earth-centred, Earth-fixed (m)."""
    s, c = math.sin(lat_rad), math.cos(lat_rad)
    n = WGS84_A_M / math.sqrt(1.0 - _E2 * s * s)
    return (
        (n + alt_m) * c * math.cos(lon_rad),
        (n + alt_m) * c * math.sin(lon_rad),
        (n * (1.0 - _E2) + alt_m) * s,
    )


def ecef_to_geodetic(x_m: float, y_m: float, z_m: float) -> tuple[float, float, float]:
    """Earth-centred, Earth-fixed -> WGS84 (lat_rad, lon_rad, alt_m), Heikkinen's closed
    form. Defined away from the Earth's centre (any point a vessel can be)."""
    a2, b2 = WGS84_A_M * WGS84_A_M, _B * _B
    z2 = z_m * z_m
    p2 = x_m * x_m + y_m * y_m
    p = math.sqrt(p2)
    f = 54.0 * b2 * z2
    g = p2 + (1.0 - _E2) * z2 - _E2 * (a2 - b2)
    c = _E2 * _E2 * f * p2 / (g * g * g)
    s = (1.0 + c + math.sqrt(c * c + 2.0 * c)) ** (1.0 / 3.0)
    k = s + 1.0 + 1.0 / s
    big_p = f / (3.0 * k * k * g * g)
    q = math.sqrt(1.0 + 2.0 * _E2 * _E2 * big_p)
    r0 = -big_p * _E2 * p / (1.0 + q) + math.sqrt(
        max(
            0.0,
            0.5 * a2 * (1.0 + 1.0 / q)
            - big_p * (1.0 - _E2) * z2 / (q * (1.0 + q))
            - 0.5 * big_p * p2,
        )
    )
    d = p - _E2 * r0
    u = math.sqrt(d * d + z2)
    v = math.sqrt(d * d + (1.0 - _E2) * z2)
    z0 = b2 * z_m / (WGS84_A_M * v)
    alt = u * (1.0 - b2 / (WGS84_A_M * v))
    return math.atan2(z_m + _EP2 * z0, p), math.atan2(y_m, x_m), alt


class TangentPlane:
    """The datum's ECEF position and the rotation ECEF <-> NED, computed once."""

    __slots__ = ("_alt_m", "_cl", "_cp", "_o", "_sl", "_sp")

    def __init__(self, datum: Datum) -> None:
        lat, lon = math.radians(datum.lat_deg), math.radians(datum.lon_deg)
        self._alt_m = datum.alt_m
        self._o = geodetic_to_ecef(lat, lon, datum.alt_m)
        self._sp, self._cp = math.sin(lat), math.cos(lat)
        self._sl, self._cl = math.sin(lon), math.cos(lon)

    def to_geodetic(self, north_m: float, east_m: float) -> tuple[float, float]:
        """(lat_deg, lon_deg) of the plane's point (down = 0)."""
        sp, cp, sl, cl = self._sp, self._cp, self._sl, self._cl
        # NED -> ECEF offsets (the transpose of the ECEF -> NED rotation), down = 0
        dx = -sp * cl * north_m - sl * east_m
        dy = -sp * sl * north_m + cl * east_m
        dz = cp * north_m
        ox, oy, oz = self._o
        lat, lon, _alt = ecef_to_geodetic(ox + dx, oy + dy, oz + dz)
        return math.degrees(lat), math.degrees(lon)

    def to_ned(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        """(north_m, east_m) of a geodetic point at the datum's height."""
        x, y, z = geodetic_to_ecef(math.radians(lat_deg), math.radians(lon_deg), self._alt_m)
        ox, oy, oz = self._o
        dx, dy, dz = x - ox, y - oy, z - oz
        sp, cp, sl, cl = self._sp, self._cp, self._sl, self._cl
        north = -sp * cl * dx - sp * sl * dy + cp * dz
        east = -sl * dx + cl * dy
        return north, east


@lru_cache(maxsize=64)
def tangent_plane(datum: Datum) -> TangentPlane:
    """The (cached) tangent plane of ``datum``."""
    return TangentPlane(datum)


def ned_to_geodetic(north_m: float, east_m: float, datum: Datum) -> tuple[float, float]:
    """(lat_deg, lon_deg) of the tangent-plane point north_m, east_m from the datum."""
    return tangent_plane(datum).to_geodetic(north_m, east_m)


def geodetic_to_ned(lat_deg: float, lon_deg: float, datum: Datum) -> tuple[float, float]:
    """(north_m, east_m) of a geodetic point on the datum's tangent plane (its height taken as
    the datum's)."""
    return tangent_plane(datum).to_ned(lat_deg, lon_deg)
