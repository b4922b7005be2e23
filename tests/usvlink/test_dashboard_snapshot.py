"""The dashboard's snapshot builder, pure: from what was heard to what is shown."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pytest

from usvlink.bus.codec import Detection, ObstacleReport, VesselState
from usvlink.companion.policy import LinkState
from usvlink.dashboard.model import RunState
from usvlink.dashboard.snapshot import Heard, MavHeard, build_snapshot, run_state
from usvlink.scenario import Role, Scenario, load_scenario

ZETA = 0.0323905325443787


@pytest.fixture(scope="module")
def case2(case2_path: Path) -> Scenario:
    return load_scenario(case2_path)


def state(vid: int, north: float, east: float, stamp: float = 50.0) -> VesselState:
    return VesselState(vid, 1, stamp, north, east, 0.0, 0.0, 0.0, 0.2, 0.0, 0.0)


def heard(**kw: Any) -> Heard:
    base: dict[str, Any] = dict(
        now_s=1000.0,
        states={},
        diag={},
        obstacles={},
        alive=frozenset(),
        mavlink={},
        state_rates_hz={},
    )
    base.update(kw)
    return Heard(**base)


def test_nothing_heard_is_waiting(case2: Scenario) -> None:
    snap = build_snapshot(case2, heard(), ())
    assert snap.run_state == RunState.WAITING and snap.sim_time_s is None
    assert [v.role for v in snap.vessels] == [Role.LEADER, *[Role.FOLLOWER] * 3]
    assert all(v.distance_m is None for v in snap.vessels)
    assert snap.alarm_count == 4  # no heartbeat from anyone


def test_distances_between_control_points_and_radio_range(case2: Scenario) -> None:
    h = heard(
        states={0: state(0, 10.0, 0.0), 1: state(1, 10.0, -4.0), 3: state(3, 0.0, 0.0)},
        mavlink={k: MavHeard(last_heartbeat_s=999.5, mode="MANUAL") for k in (1, 2, 3, 4)},
        alive=frozenset({0, 1}),
    )
    snap = build_snapshot(case2, h, ((990.0, 40.0), (999.0, 49.0)))
    v1 = snap.vessels[1]
    assert v1.distance_m == pytest.approx(4.0)  # both headings north: zeta cancels
    assert v1.in_radio_range is True and v1.alive
    assert v1.mavlink.heartbeat_age_s == pytest.approx(0.5)
    assert snap.vessels[3].distance_m is None  # its leader (2) not heard
    assert snap.run_state == RunState.RUNNING and snap.speed_factor == pytest.approx(1.0)
    assert snap.alarm_count == 2  # companions 2 and 3 not heard while the fleet runs


def test_beyond_l_is_out_of_range_and_an_alarm(case2: Scenario) -> None:
    h = heard(
        states={0: state(0, 0.0, 0.0), 1: state(1, 0.0, -12.0)},
        mavlink={k: MavHeard(last_heartbeat_s=999.9) for k in (1, 2, 3, 4)},
    )
    v1 = build_snapshot(case2, h, ()).vessels[1]
    assert v1.in_radio_range is False and v1.distance_m == pytest.approx(12.0)


def test_obstacle_distance_from_the_vessels_own_detections(case2: Scenario) -> None:
    det = Detection(1, 15.0, 1.46, 0.5, 0.0, 0.0)
    h = heard(
        states={1: state(1, 10.0, 1.46)},
        obstacles={1: ObstacleReport(1, 3, 50.0, (det,)), 2: ObstacleReport(2, 3, 50.0, ())},
    )
    views = build_snapshot(case2, h, ()).vessels
    assert views[1].obstacle_distance_m == pytest.approx(5.0 - ZETA - 0.5)
    assert views[2].obstacle_distance_m is None


def test_diagnostics_of_the_wrong_type_are_shown_as_unknown(case2: Scenario) -> None:
    """Diagnostics come as JSON from another process: nothing in them is trusted."""
    h = heard(
        diag={
            1: {
                "link": "LINK_LOST",
                "tau_u_n": 12.5,
                "z": [0.2, -0.5, 0.1],
                "outside": 1,
                "telemetry_rate_findings": ["ODOMETRY arrives at 40.0 Hz"],
                "command_hold_ms": 40.0,
                "autopilot_param_findings": ["MOT_SLEWRATE 100 %/s: ...", 7, ""],
            },
            2: {
                "link": "bogus",
                "tau_u_n": "12",
                "z": [1, "x"],
                "outside": True,
                "saturated": 1,
                "telemetry_rate_findings": "yes",
                "command_hold_ms": "40",
                "autopilot_param_findings": "MOT_SLEWRATE",
            },
            3: {"tau_u_n": math.inf, "leader_age_s": None, "z": "no"},
        }
    )
    v1, v2, v3 = build_snapshot(case2, h, ()).vessels[1:]
    assert (v1.link, v1.tau_u_n, v1.funnel_margin, v1.outside) == (LinkState.LOST, 12.5, 0.5, 1)
    assert (v2.link, v2.tau_u_n, v2.funnel_margin, v2.outside, v2.saturated) == (
        LinkState.WAITING,
        None,
        None,
        0,
        False,
    )
    assert (v3.tau_u_n, v3.leader_age_s, v3.funnel_margin) == (None, None, None)
    assert (v1.loop_rate_short, v2.loop_rate_short, v3.loop_rate_short) == (True, False, False)
    assert (v1.hold_ms, v1.hold_long, v2.hold_ms, v2.hold_long) == (40.0, True, None, False)
    assert (v1.param_findings, v2.param_findings) == (("MOT_SLEWRATE",), ())


def test_run_state_from_fleet_time_history() -> None:
    assert run_state((), 10.0) == (RunState.WAITING, None)
    assert run_state(((0.0, 5.0), (2.0, 9.0)), 2.1) == (RunState.RUNNING, 2.0)
    assert run_state(((0.0, 5.0), (2.0, 5.0)), 2.1)[0] == RunState.STOPPED  # not moving
    assert run_state(((0.0, 5.0), (2.0, 9.0)), 9.0)[0] == RunState.STOPPED  # nothing new


def test_a_companion_that_goes_is_an_event(case2: Scenario) -> None:
    from usvlink.dashboard.model import events_between

    up = build_snapshot(case2, heard(alive=frozenset({0, 1, 2, 3})), ())
    down = build_snapshot(case2, heard(alive=frozenset({0, 1, 2})), ())
    assert [e.split(": ", 1)[1] for e in events_between(up, down)] == ["companion GONE"]
    assert [e.split(": ", 1)[1] for e in events_between(down, up)] == ["companion back"]


def test_the_shown_time_counts_from_the_first_state_heard(case2: Scenario) -> None:
    """The bus's stamps are UTC: the dashboard's t is the fleet's time since the first state
    it heard, and a state's age is against the newest stamp, both UTC."""
    utc = 1_798_761_600.0
    h = heard(
        states={
            0: state(0, 10.0, 0.0, stamp=utc + 42.5),
            1: state(1, 10.0, -4.0, stamp=utc + 42.3),
        },
        first_stamp_s=utc,
    )
    snap = build_snapshot(case2, h, ())
    assert snap.sim_time_s == pytest.approx(42.5)
    assert snap.vessels[1].state_age_s == pytest.approx(0.2)
    assert build_snapshot(case2, heard(states=h.states), ()).sim_time_s == 0.0
