"""Where a vessel steers in GUIDED, RTL and LOITER, and the (surge speed, yaw rate) that gets it
there: pure, no sockets and no clocks.

A ``NavTarget`` is one of Rover's navigation submodes (``ModeGuided::SubMode``):

- ``wp``: to a point at a speed (``set_desired_location``; DO_REPOSITION, a position target,
  RTL to home), reached within ``WP_RADIUS`` or once past it, then held as a loiter (a boat
  loiters where Rover's ground vehicle would stop: ``ModeGuided::update``);
- ``heading``: a heading at a speed (``set_desired_heading_and_speed``: a velocity target, a
  yaw target, SET_ATTITUDE_TARGET with a quaternion), ``turn_rate``: a yaw rate at a speed
  (``set_desired_turn_rate_and_speed``); both lapse to a loiter when not renewed for 3 s
  ("target not received last 3secs, stopping");
- ``loiter``: hold station about a point (``ModeLoiter``): inside ``LOIT_RADIUS`` the boat drifts
  with no thrust; outside it heads back at ``LOIT_SPEED_GAIN`` times its distance beyond the
  radius, at most the default speed;
- ``stop``.

Rover's speed and steering-rate controllers are taken as perfect: the vessel sails the speed and
turn rate asked (the simulator's kinematic ``KIND_VELOCITY``), the yaw rate limited to
``ATC_STR_RAT_MAX``. Headings are radians from north, positions metres north/east of the fleet's
datum (Rover's EKF origin).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from sitl.guidance import Leg, los_command, reached
from usvlink.control.angles import wrap

#: Rover's guided targets lapse when not renewed (``ModeGuided::update``: 3000 ms).
TARGET_TIMEOUT_S = 3.0
#: Line-of-sight guidance on a leg: lookahead distance and heading gain.
LOS_LOOKAHEAD_M = 3.0
LOS_HEADING_GAIN_PER_S = 0.5


class Pose(NamedTuple):
    """The vessel as its autopilot estimates it (north, east in metres; yaw from north)."""

    north_m: float
    east_m: float
    yaw_rad: float


@dataclass(frozen=True)
class NavTarget:
    """One of Rover's navigation submodes (see the module docstring)."""

    kind: str  # "wp", "heading", "turn_rate", "loiter", "stop"
    north_m: float = 0.0
    east_m: float = 0.0
    speed_mps: float = 0.0
    yaw_rad: float = 0.0
    yaw_rate_radps: float = 0.0
    set_s: float = 0.0  # simulated time the target was given
    #: a ``wp`` leg's start: where the vessel was when the point was given
    start_north_m: float = 0.0
    start_east_m: float = 0.0


STOP = NavTarget("stop")


def loiter_at(pose: Pose, t_s: float) -> NavTarget:
    """``ModeLoiter::_enter`` for a boat: hold station where it is."""
    return NavTarget("loiter", pose.north_m, pose.east_m, set_s=t_s)


def to_point(north_m: float, east_m: float, speed_mps: float, pose: Pose, t_s: float) -> NavTarget:
    """``set_desired_location``: a leg from where the vessel is to the point."""
    return NavTarget(
        "wp", north_m, east_m, speed_mps, set_s=t_s,
        start_north_m=pose.north_m, start_east_m=pose.east_m,
    )  # fmt: skip


class Limits(NamedTuple):
    """The parameters navigation reads (Rover's names): WP_RADIUS, the default speed (WP_SPEED),
    ATC_STR_RAT_MAX in rad/s, LOIT_RADIUS, LOIT_SPEED_GAIN."""

    wp_radius_m: float
    speed_default_mps: float
    max_yaw_rate_radps: float
    loiter_radius_m: float
    loiter_speed_gain: float


class Steer(NamedTuple):
    """What navigation asks of the vessel now, and whether the target was just reached or just
    lapsed (either way the caller switches to a loiter)."""

    speed_mps: float
    yaw_rate_radps: float
    reached: bool = False
    lapsed: bool = False


def _limit(rate: float, limits: Limits) -> float:
    return max(-limits.max_yaw_rate_radps, min(limits.max_yaw_rate_radps, rate))


def to_heading(yaw_rad: float, pose: Pose, limits: Limits) -> float:
    """Yaw rate that turns the vessel onto ``yaw_rad`` (proportional, limited)."""
    return _limit(LOS_HEADING_GAIN_PER_S * wrap(yaw_rad - pose.yaw_rad), limits)


def steer(target: NavTarget, pose: Pose, t_s: float, limits: Limits) -> Steer:
    """(surge speed, yaw rate) toward ``target`` from ``pose`` at simulated ``t_s``."""
    kind = target.kind
    if kind == "wp":
        leg = Leg(target.start_north_m, target.start_east_m, target.north_m, target.east_m)
        if reached(leg, pose.north_m, pose.east_m, limits.wp_radius_m):
            return Steer(0.0, 0.0, reached=True)
        speed, rate = los_command(
            leg, pose.north_m, pose.east_m, pose.yaw_rad, target.speed_mps,
            LOS_LOOKAHEAD_M, LOS_HEADING_GAIN_PER_S, limits.max_yaw_rate_radps,
        )  # fmt: skip
        return Steer(speed, rate)
    if kind in ("heading", "turn_rate"):
        if t_s - target.set_s > TARGET_TIMEOUT_S:
            return Steer(0.0, 0.0, lapsed=True)
        if kind == "heading":
            return Steer(target.speed_mps, to_heading(target.yaw_rad, pose, limits))
        return Steer(target.speed_mps, _limit(target.yaw_rate_radps, limits))
    if kind == "loiter":
        dn, de = target.north_m - pose.north_m, target.east_m - pose.east_m
        beyond = math.hypot(dn, de) - limits.loiter_radius_m
        if beyond <= 0.0:
            return Steer(0.0, 0.0)
        speed = min(limits.speed_default_mps, limits.loiter_speed_gain * beyond)
        return Steer(speed, to_heading(math.atan2(de, dn), pose, limits))
    return Steer(0.0, 0.0)


# ---- the messages that set targets (GCS_MAVLINK_Rover) -----------------------------------

POS_IGNORE = 0b0000_0000_0111
VEL_IGNORE = 0b0000_0011_1000
ACC_IGNORE = 0b0001_1100_0000
YAW_IGNORE = 0b0100_0000_0000
YAW_RATE_IGNORE = 0b1000_0000_0000
#: SET_ATTITUDE_TARGET type_mask bits
ATT_YAW_RATE_IGNORE = 4
ATT_THROTTLE_IGNORE = 64


class PositionTarget(NamedTuple):
    """The fields of SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT that Rover reads, the
    position already in metres north/east of the datum (None: ignored)."""

    type_mask: int
    north_m: float | None
    east_m: float | None
    vx: float
    vy: float
    yaw_rad: float
    yaw_rate_radps: float
    body_frame: bool  # velocities and yaw relative to the vessel's heading


def position_target(
    msg: PositionTarget, pose: Pose, speed_default_mps: float, t_s: float
) -> NavTarget | str | None:
    """``handle_set_position_target_local_ned`` / ``_global_int``: the new target; a string
    when Rover refuses with a text (acceleration not ignored); None when it ignores the mask.
    ``speed_default_mps`` (``get_speed_default``) caps a velocity and is a point's speed."""
    mask = msg.type_mask
    pos_ignore = (mask & POS_IGNORE) != 0
    vel_ignore = (mask & VEL_IGNORE) != 0
    acc_ignore = (mask & ACC_IGNORE) != 0
    yaw_ignore = (mask & YAW_IGNORE) != 0
    rate_ignore = (mask & YAW_RATE_IGNORE) != 0
    speed = 0.0
    yaw = 0.0
    if not vel_ignore:
        speed = min(math.hypot(msg.vx, msg.vy), speed_default_mps)
        yaw = math.atan2(msg.vy, msg.vx)
        if msg.body_frame:
            yaw = wrap(yaw + pose.yaw_rad)
    if not yaw_ignore:
        yaw = wrap(msg.yaw_rad + pose.yaw_rad) if msg.body_frame else msg.yaw_rad
    rate = 0.0 if rate_ignore else msg.yaw_rate_radps
    reverse = not vel_ignore and not (yaw_ignore and rate_ignore) and msg.vx < 0.0
    direction = -1.0 if reverse else 1.0
    if not acc_ignore:
        return "acc"
    if not pos_ignore:
        if msg.north_m is None or msg.east_m is None:
            return None
        return to_point(msg.north_m, msg.east_m, speed_default_mps, pose, t_s)
    if not vel_ignore and rate_ignore:
        return NavTarget("heading", speed_mps=direction * speed, yaw_rad=yaw, set_s=t_s)
    if not vel_ignore and yaw_ignore:
        return NavTarget("turn_rate", speed_mps=direction * speed, yaw_rate_radps=rate, set_s=t_s)
    if vel_ignore and not yaw_ignore and rate_ignore:
        return NavTarget("heading", yaw_rad=yaw, set_s=t_s)
    if vel_ignore and yaw_ignore and not rate_ignore:
        return NavTarget("turn_rate", yaw_rate_radps=rate, set_s=t_s)
    return None


def attitude_target(
    type_mask: int,
    q: tuple[float, float, float, float],
    body_yaw_rate_radps: float,
    thrust: float,
    speed_default_mps: float,
    t_s: float,
) -> NavTarget | None:
    """``handle_set_attitude_target``: thrust in [-1, 1] is a fraction of the default speed; the
    yaw from the quaternion, or the body yaw rate unless that is ignored."""
    if type_mask & ATT_THROTTLE_IGNORE:
        return None
    speed = speed_default_mps * max(-1.0, min(1.0, thrust))
    if type_mask & ATT_YAW_RATE_IGNORE:
        w, x, y, z = q
        yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
        return NavTarget("heading", speed_mps=speed, yaw_rad=yaw, set_s=t_s)
    return NavTarget("turn_rate", speed_mps=speed, yaw_rate_radps=body_yaw_rate_radps, set_s=t_s)
