"""Line-of-sight waypoint guidance for a kinematic leader in AUTO: pure.

The leader sails the leg from the previous waypoint to the current one at ``speed_mps``. Its
heading reference is the lookahead-based LOS law (Fossen, *Handbook of Marine Craft
Hydrodynamics and Motion Control*, sec. 12.4): chi_d = chi_path - atan(e / Delta), with e the
cross-track error and Delta the lookahead distance. Its yaw rate is proportional to the heading
error, limited to ``max_yaw_rate_radps`` (Rover's ``ATC_STR_RAT_MAX``). A waypoint is reached
within ``radius_m`` of it (Rover's ``WP_RADIUS``) or once the boat is past it along the leg.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from usvlink.control.angles import wrap


class Leg(NamedTuple):
    """From (north, east) ``start`` to ``end``, in metres."""

    start_north_m: float
    start_east_m: float
    end_north_m: float
    end_east_m: float


def leg_errors(leg: Leg, north_m: float, east_m: float) -> tuple[float, float, float]:
    """(path angle chi, cross-track error e (positive: starboard of the leg), distance still
    to go along the leg)."""
    dn = leg.end_north_m - leg.start_north_m
    de = leg.end_east_m - leg.start_east_m
    length = math.hypot(dn, de)
    if length < 1e-9:
        return 0.0, 0.0, math.hypot(leg.end_north_m - north_m, leg.end_east_m - east_m)
    chi = math.atan2(de, dn)
    pn, pe = north_m - leg.start_north_m, east_m - leg.start_east_m
    along = pn * math.cos(chi) + pe * math.sin(chi)
    cross = -pn * math.sin(chi) + pe * math.cos(chi)
    return chi, cross, length - along


def los_command(
    leg: Leg,
    north_m: float,
    east_m: float,
    psi_rad: float,
    speed_mps: float,
    lookahead_m: float,
    heading_gain_per_s: float,
    max_yaw_rate_radps: float,
) -> tuple[float, float]:
    """(surge speed, yaw rate) that steer onto the leg and along it."""
    chi, cross, _ = leg_errors(leg, north_m, east_m)
    chi_d = chi - math.atan2(cross, lookahead_m)
    r = heading_gain_per_s * wrap(chi_d - psi_rad)
    return speed_mps, max(-max_yaw_rate_radps, min(max_yaw_rate_radps, r))


def reached(leg: Leg, north_m: float, east_m: float, radius_m: float) -> bool:
    """Within ``radius_m`` of the leg's end, or past it along the leg."""
    _, _, to_go = leg_errors(leg, north_m, east_m)
    close = math.hypot(leg.end_north_m - north_m, leg.end_east_m - east_m) <= radius_m
    return close or to_go <= 0.0
