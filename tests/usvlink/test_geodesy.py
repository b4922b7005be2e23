"""Geodesy: the fleet frame is the exact WGS84 tangent plane at the datum."""

from __future__ import annotations

import math

import pymap3d
import pytest
from hypothesis import given
from hypothesis import strategies as st

from usvlink.geodesy import (
    Datum,
    ecef_to_geodetic,
    geodetic_to_ecef,
    geodetic_to_ned,
    ned_to_geodetic,
)

DATUM = Datum(63.4305, 10.3951, 0.0)
WGS84_A_M = 6378137.0
WGS84_E2 = 6.69437999014e-3


def ecef(lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, float, float]:
    """Textbook WGS84 geodetic -> ECEF (an independent reference for the test)."""
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    n = WGS84_A_M / math.sqrt(1.0 - WGS84_E2 * math.sin(lat) ** 2)
    return (
        (n + alt_m) * math.cos(lat) * math.cos(lon),
        (n + alt_m) * math.cos(lat) * math.sin(lon),
        (n * (1.0 - WGS84_E2) + alt_m) * math.sin(lat),
    )


def tangent_plane(lat_deg: float, lon_deg: float, datum: Datum) -> tuple[float, float]:
    """North and east of a point on the datum's tangent plane, from ECEF differences."""
    x, y, z = ecef(lat_deg, lon_deg, datum.alt_m)
    x0, y0, z0 = ecef(datum.lat_deg, datum.lon_deg, datum.alt_m)
    dx, dy, dz = x - x0, y - y0, z - z0
    lat0, lon0 = math.radians(datum.lat_deg), math.radians(datum.lon_deg)
    north = (
        -math.sin(lat0) * math.cos(lon0) * dx
        - math.sin(lat0) * math.sin(lon0) * dy
        + math.cos(lat0) * dz
    )
    east = -math.sin(lon0) * dx + math.cos(lon0) * dy
    return north, east


@pytest.mark.parametrize(
    ("lat_deg", "lon_deg"),
    [
        (63.4305 + 300.0 / 111_200.0, 10.3951),  # ~300 m north
        (63.4305, 10.3951 + 1000.0 / 49_800.0),  # ~1 km east, where an equirectangular
        (63.4395, 10.4130),  # approximation is 16 cm off; ~1 km north-east
    ],
)
def test_reference_point_pairs(lat_deg: float, lon_deg: float) -> None:
    want = tangent_plane(lat_deg, lon_deg, DATUM)
    got = geodetic_to_ned(lat_deg, lon_deg, DATUM)
    assert got == pytest.approx(want, abs=1e-3)
    lat, lon = ned_to_geodetic(*want, DATUM)
    assert (lat, lon) == pytest.approx((lat_deg, lon_deg), abs=1e-8)  # ~1 mm


@given(st.floats(-5000, 5000), st.floats(-5000, 5000))
def test_round_trip(north: float, east: float) -> None:
    lat, lon = ned_to_geodetic(north, east, DATUM)
    n2, e2 = geodetic_to_ned(lat, lon, DATUM)
    # the return leg takes the point at the datum's height, which the tangent plane leaves by
    # d^2 / 2R: the error grows as d^3 / 2R^2 (1 um at 100 m, 1.6 mm at 5 km)
    d = math.hypot(north, east)
    bound = 1.2 * d**3 / (2.0 * WGS84_A_M**2) + 1e-8  # and 10 nm of floating point
    assert math.hypot(n2 - north, e2 - east) <= bound


def test_scale_at_the_datum() -> None:
    lat, _ = ned_to_geodetic(1000.0, 0.0, DATUM)
    assert (lat - DATUM.lat_deg) * 111_000 == pytest.approx(1000.0, rel=0.01)


@given(
    st.floats(-80.0, 80.0),
    st.floats(-180.0, 180.0),
    st.floats(-100.0, 3000.0),
    st.floats(-20_000.0, 20_000.0),
    st.floats(-20_000.0, 20_000.0),
)
def test_both_directions_match_pymap3d(
    lat0: float, lon0: float, alt0: float, north: float, east: float
) -> None:
    """The scalar tangent plane is pymap3d's arithmetic: anywhere a fleet can sail, within
    20 km of its datum, at heights from below sea level to a mountain lake."""
    datum = Datum(lat0, lon0, alt0)
    want_lat, want_lon, _ = pymap3d.ned2geodetic(north, east, 0.0, lat0, lon0, alt0)
    lat, lon = ned_to_geodetic(north, east, datum)
    assert lat == pytest.approx(float(want_lat), abs=1e-11)  # ~1 um
    assert math.remainder(lon - float(want_lon), 360.0) == pytest.approx(0.0, abs=1e-11)
    want_n, want_e, _ = pymap3d.geodetic2ned(lat, lon, alt0, lat0, lon0, alt0)
    got_n, got_e = geodetic_to_ned(lat, lon, datum)
    assert (got_n, got_e) == pytest.approx((float(want_n), float(want_e)), abs=1e-6)


def test_ecef_round_trip_keeps_height() -> None:
    for lat_deg, lon_deg, alt_m in [(0.0, 0.0, 0.0), (63.4, 10.4, 12.5), (-45.0, 170.0, -30.0)]:
        x, y, z = geodetic_to_ecef(math.radians(lat_deg), math.radians(lon_deg), alt_m)
        lat, lon, alt = ecef_to_geodetic(x, y, z)
        assert (math.degrees(lat), math.degrees(lon)) == pytest.approx(
            (lat_deg, lon_deg), abs=1e-12
        )
        assert alt == pytest.approx(alt_m, abs=1e-6)
