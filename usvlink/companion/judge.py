"""Every input judged on arrival, pure: neighbour states, detections and the vessel's own pose.

A value is refused, with its reason, when it is not finite, not physically plausible (beyond the
configured position, speed and yaw-rate limits), stamped in the future of the receiver's clock
beyond a small tolerance, already older than the receiver will use (``max_age_s``: a replay of
an old state, which would only put the link in LINK_LOST), or not newer than what was already
taken from the same sender (a replay or a duplicate). A stamp far older than the last one but
recent on the receiver's clock (a restarted sender clock) is taken again. Nothing here raises on
bad input.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from enum import StrEnum

from usvlink.bus.codec import ObstacleReport, VesselState
from usvlink.companion.policy import CLOCK_RESTART_S, FUTURE_TOLERANCE_S

#: Defaults for a small surface vessel in a fleet spanning a few kilometres.
MAX_POSITION_M = 100_000.0
MAX_SPEED_MPS = 20.0
MAX_YAW_RATE_RADPS = 10.0
MAX_OBSTACLE_RADIUS_M = 10_000.0


class Verdict(StrEnum):
    OK = "ok"
    NON_FINITE = "non_finite"
    IMPLAUSIBLE = "implausible"
    FUTURE = "future_stamp"
    STALE = "not_newer"  # a replay, a duplicate, or a rewound sequence at an old stamp
    TOO_OLD = "too_old"  # older on arrival than the receiver would use it
    WRONG_SENDER = "wrong_sender"


@dataclass(frozen=True)
class Limits:
    """What the receiver will believe of a vessel."""

    max_position_m: float = MAX_POSITION_M
    max_speed_mps: float = MAX_SPEED_MPS
    max_yaw_rate_radps: float = MAX_YAW_RATE_RADPS
    future_tolerance_s: float = FUTURE_TOLERANCE_S
    #: A state, a report, already this old on the receiver's clock is refused on arrival.
    max_state_age_s: float = math.inf
    max_report_age_s: float = math.inf


def _finite(values: Iterable[float]) -> bool:
    return all(math.isfinite(v) for v in values)


def judge_pose(
    limits: Limits, north_m: float, east_m: float, psi_rad: float, u: float, v: float, r: float
) -> Verdict:
    """A neighbour's pose and body velocities in the fleet frame: as ``judge_own_pose``, and
    within the speed and yaw-rate limits."""
    verdict = judge_own_pose(limits, north_m, east_m, psi_rad, u, v, r)
    if verdict != Verdict.OK:
        return verdict
    if math.hypot(u, v) > limits.max_speed_mps or abs(r) > limits.max_yaw_rate_radps:
        return Verdict.IMPLAUSIBLE
    return Verdict.OK


def judge_own_pose(limits: Limits, north_m: float, east_m: float, *rest: float) -> Verdict:
    """The vessel's own pose from its autopilot (an authenticated, connected link): finite and
    inside the operating area. Its speeds are measurements, believed even beyond the limits
    put on neighbours: a vessel really spinning must still be controlled."""
    if not _finite((north_m, east_m, *rest)):
        return Verdict.NON_FINITE
    if max(abs(north_m), abs(east_m)) > limits.max_position_m:
        return Verdict.IMPLAUSIBLE
    return Verdict.OK


def judge_stamp(
    limits: Limits, stamp_s: float, now_s: float | None, max_age_s: float = math.inf
) -> Verdict:
    """A stamp against the receiver's clock (None: not known yet)."""
    if not math.isfinite(stamp_s) or stamp_s < 0.0:
        return Verdict.NON_FINITE
    if now_s is not None:
        if stamp_s > now_s + limits.future_tolerance_s:
            return Verdict.FUTURE
        if stamp_s < now_s - max_age_s:
            return Verdict.TOO_OLD
    return Verdict.OK


def judge_state(
    limits: Limits,
    state: VesselState,
    expected_sender: int,
    last: VesselState | None,
    now_s: float | None,
) -> Verdict:
    """A neighbour's state, against the last one taken from it and the receiver's clock."""
    verdict = _sender_and_stamp(
        limits, state.vessel_id, expected_sender, state.stamp_s, now_s, limits.max_state_age_s
    )
    if verdict != Verdict.OK:
        return verdict
    s = state
    verdict = judge_pose(limits, s.north_m, s.east_m, s.psi_rad, s.u_mps, s.v_mps, s.r_radps)
    if verdict != Verdict.OK:
        return verdict
    return _newer(s.stamp_s, last.stamp_s if last is not None else None)


def _sender_and_stamp(
    limits: Limits,
    sender: int,
    expected_sender: int,
    stamp_s: float,
    now_s: float | None,
    max_age_s: float,
) -> Verdict:
    if sender != expected_sender:
        return Verdict.WRONG_SENDER
    return judge_stamp(limits, stamp_s, now_s, max_age_s)


def _newer(stamp_s: float, last_s: float | None) -> Verdict:
    """Newer than the last taken, or so much older that the sender's clock restarted."""
    if last_s is None or stamp_s > last_s or last_s - stamp_s > CLOCK_RESTART_S:
        return Verdict.OK
    return Verdict.STALE


def judge_report(
    limits: Limits,
    report: ObstacleReport,
    expected_sender: int,
    last: ObstacleReport | None,
    now_s: float | None,
) -> Verdict:
    """An obstacle report of the vessel's own sensors."""
    verdict = _sender_and_stamp(
        limits, report.vessel_id, expected_sender, report.stamp_s, now_s, limits.max_report_age_s
    )
    if verdict != Verdict.OK:
        return verdict
    for d in report.detections:
        if not _finite((d.north_m, d.east_m, d.radius_m)):
            return Verdict.NON_FINITE
        if max(abs(d.north_m), abs(d.east_m)) > limits.max_position_m:
            return Verdict.IMPLAUSIBLE
        if not 0.0 <= d.radius_m <= MAX_OBSTACLE_RADIUS_M:
            return Verdict.IMPLAUSIBLE
    return _newer(report.stamp_s, last.stamp_s if last is not None else None)
