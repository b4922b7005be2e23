"""Inputs judged on arrival, pure: what a companion refuses to believe, and why."""

from __future__ import annotations

import math

import pytest

from usvlink.bus.codec import Detection, ObstacleReport, VesselState
from usvlink.companion.judge import Limits, Verdict, judge_pose, judge_report, judge_state
from usvlink.companion.policy import Sample, judge_sample

LIMITS = Limits()


def state(**kw: float) -> VesselState:
    base = dict(
        vessel_id=0, seq=10, stamp_s=50.0, north_m=10.0, east_m=2.0, lat_deg=63.0,
        lon_deg=10.0, psi_rad=0.1, u_mps=0.2, v_mps=0.0, r_radps=0.01,
    )  # fmt: skip
    base.update(kw)
    return VesselState(**base)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("change", "verdict"),
    [
        ({}, Verdict.OK),
        ({"vessel_id": 3}, Verdict.WRONG_SENDER),
        ({"stamp_s": 1e9}, Verdict.FUTURE),  # once latched the leader for the rest of the run
        ({"stamp_s": 50.2}, Verdict.FUTURE),  # forged "0.2 s ahead", continuously
        ({"stamp_s": 50.04}, Verdict.OK),  # same-clock jitter
        ({"stamp_s": -1.0}, Verdict.NON_FINITE),
        ({"north_m": 1e308}, Verdict.IMPLAUSIBLE),  # once an OverflowError in the controller
        ({"east_m": math.nan}, Verdict.NON_FINITE),
        ({"u_mps": 25.0}, Verdict.IMPLAUSIBLE),
        ({"r_radps": -11.0}, Verdict.IMPLAUSIBLE),
    ],
)
def test_a_neighbours_state(change: dict[str, float], verdict: Verdict) -> None:
    assert judge_state(LIMITS, state(**change), 0, None, 50.0) == verdict


def test_replays_and_duplicates_are_not_newer() -> None:
    last = state(stamp_s=50.0, seq=10)
    assert judge_state(LIMITS, state(stamp_s=50.0, seq=10), 0, last, 50.1) == Verdict.STALE
    assert judge_state(LIMITS, state(stamp_s=49.9, seq=9), 0, last, 50.1) == Verdict.STALE
    assert judge_state(LIMITS, state(stamp_s=50.005, seq=11), 0, last, 50.1) == Verdict.OK
    # a publisher restarted (sequence from 1) on the same clock: newer stamp, taken
    assert judge_state(LIMITS, state(stamp_s=50.005, seq=1), 0, last, 50.1) == Verdict.OK
    # the sender's clock restarted (an autopilot reboot): far older, taken again
    assert judge_state(LIMITS, state(stamp_s=0.5, seq=1), 0, last, 0.5) == Verdict.OK


def test_a_state_already_too_old_to_use_is_refused_on_arrival() -> None:
    limits = Limits(max_state_age_s=0.25, max_report_age_s=0.5)
    last = state(stamp_s=50.0, seq=10)
    # a replay of a state from 2 s ago once passed as "the sender's clock restarted"
    assert judge_state(limits, state(stamp_s=48.0, seq=5), 0, last, 50.01) == Verdict.TOO_OLD
    assert judge_state(limits, state(stamp_s=49.8, seq=11), 0, None, 50.01) == Verdict.OK
    report = ObstacleReport(1, 3, 49.4, ())
    assert judge_report(limits, report, 1, None, 50.0) == Verdict.TOO_OLD
    assert judge_report(limits, report._replace(stamp_s=49.6), 1, None, 50.0) == Verdict.OK
    # the sender and the receiver restarted together (one simulator): recent, taken again
    assert judge_state(limits, state(stamp_s=0.5, seq=1), 0, last, 0.55) == Verdict.OK


def test_before_the_receivers_clock_is_known_stamps_are_not_judged_for_the_future() -> None:
    assert judge_state(LIMITS, state(stamp_s=1e9), 0, None, None) == Verdict.OK


def test_obstacle_reports() -> None:
    ok = Detection(1, 15.0, 1.46, 0.0, 5.0, 0.0)
    report = ObstacleReport(1, 3, 50.0, (ok,))
    assert judge_report(LIMITS, report, 1, None, 50.0) == Verdict.OK
    assert judge_report(LIMITS, report, 2, None, 50.0) == Verdict.WRONG_SENDER
    empty_future = ObstacleReport(1, 4, 1e9, ())  # once blinded avoidance for the whole run
    assert judge_report(LIMITS, empty_future, 1, report, 50.0) == Verdict.FUTURE
    far = Detection(1, 1e7, 0.0, 0.0, 0.0, 0.0)
    assert judge_report(LIMITS, ObstacleReport(1, 5, 50.1, (far,)), 1, report, 50.1) == (
        Verdict.IMPLAUSIBLE
    )
    huge = Detection(1, 0.0, 0.0, 1e6, 0.0, 0.0)
    assert judge_report(LIMITS, ObstacleReport(1, 5, 50.1, (huge,)), 1, None, 50.1) == (
        Verdict.IMPLAUSIBLE
    )
    assert judge_report(LIMITS, report, 1, report, 50.0) == Verdict.STALE


def test_own_pose() -> None:
    assert judge_pose(LIMITS, 1.0, 2.0, 0.1, 0.5, 0.0, 0.1) == Verdict.OK
    assert judge_pose(LIMITS, math.inf, 2.0, 0.1, 0.5, 0.0, 0.1) == Verdict.NON_FINITE
    assert judge_pose(LIMITS, 1.0, 2e5, 0.1, 0.5, 0.0, 0.1) == Verdict.IMPLAUSIBLE


def test_a_telemetry_stamp_far_ahead_of_the_wall_clock_is_a_jump() -> None:
    """ODOMETRY with time_usec 1e15 once latched the leader's companion."""
    assert judge_sample(1e9, 10.0, 0.005) == Sample.JUMP
    assert judge_sample(10.005, 10.0, 0.005) == Sample.NEW
    assert judge_sample(12.0, 10.0, 1.0) == Sample.NEW  # a sped-up run after a 1 s stall
    assert judge_sample(40.0, 10.0, 1.0) == Sample.JUMP
