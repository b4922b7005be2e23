"""The constraint logic of summary.json on crafted trajectories."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from sitl.dynamics.hull import CYBERSHIP2_2005, control_point_offset_m
from sitl.scenario import World, parse_world
from sitl.summary import summarise

ZETA = control_point_offset_m(CYBERSHIP2_2005)


@pytest.fixture(scope="module")
def two_boats(case2_path: Path) -> World:
    """Case 2 cut down to the leader and follower 1 (R_m = 1.5, L = 10, l_r = 4)."""
    doc: dict[str, Any] = tomllib.loads(case2_path.read_text())
    doc["vessel"] = doc["vessel"][:2]
    return parse_world(doc)


def trajectory(gaps_m: list[float], obstacle_gap_m: float = 10.0) -> tuple[np.ndarray, np.ndarray]:
    """Leader on the north axis, follower due west of it at the given control-point gaps."""
    m = len(gaps_m)
    t = np.arange(m) * 0.1
    truth = np.zeros((m, 2, 6))
    truth[:, 0, 0] = 15.0 - ZETA  # leader's control point 15 m north, obstacle gap along y
    truth[:, 0, 1] = 1.46 + obstacle_gap_m + np.asarray(gaps_m)
    truth[:, 1, 0] = 15.0 - ZETA
    truth[:, 1, 1] = 1.46 + obstacle_gap_m
    return t, truth


def test_clean_run_holds(two_boats: World) -> None:
    t, truth = trajectory([5.0, 4.5, 4.0, 4.0])
    s = summarise(two_boats, "offline", t, truth, {})
    pair = s["pairs"]["1-0"]
    assert s["constraints_held"] is True
    assert pair["min_distance_m"] == pytest.approx(4.0)
    assert pair["max_distance_m"] == pytest.approx(5.0)
    assert pair["final_distance_error_m"] == pytest.approx(0.0, abs=1e-12)
    assert s["obstacles"]["1"]["min_distance_m"] == pytest.approx(10.0)


def test_one_sample_inside_rm_breaks_it(two_boats: World) -> None:
    t, truth = trajectory([4.0, 1.49, 4.0])
    s = summarise(two_boats, "offline", t, truth, {})
    assert s["constraints_held"] is False
    assert s["pairs"]["1-0"]["samples_below_R_m"] == 1
    assert s["pairs"]["1-0"]["t_min_distance_s"] == pytest.approx(0.1)


def test_exactly_on_the_bound_is_a_violation(two_boats: World) -> None:
    """The paper's bounds are strict: R_m < l < L."""
    t, truth = trajectory([4.0, 10.0, 4.0])
    s = summarise(two_boats, "offline", t, truth, {})
    assert s["constraints_held"] is False
    assert s["pairs"]["1-0"]["samples_beyond_L"] == 1


def test_obstacle_within_rm_breaks_it(two_boats: World) -> None:
    t, truth = trajectory([4.0, 4.0], obstacle_gap_m=1.2)
    s = summarise(two_boats, "offline", t, truth, {})
    assert s["constraints_held"] is False
    assert s["obstacles"]["1"]["min_distance_m"] == pytest.approx(1.2)
    assert s["obstacles"]["1"]["samples_below_R_m"] == 2


def test_funnel_breaches_counted_from_masks(two_boats: World) -> None:
    t, truth = trajectory([4.0, 4.0, 4.0])
    masks = {1: np.array([0, 0b000001, 0b001010])}
    s = summarise(two_boats, "offline", t, truth, masks)
    pair = s["pairs"]["1-0"]
    assert pair["funnel_breaches"] == {"e1": 1, "e2": 1, "e3": 0, "e4": 1, "e5": 0, "e6": 0}
    assert pair["funnel_violations"] == 2
    assert s["constraints_held"] is True  # funnels are reported, the constraints are distances


def test_law_bound_counts_what_the_actuator_limit_does_not(two_boats: World) -> None:
    """The law asks for at most k eps(z_limit), 428 N with k = 20, below the 500 N limit: a
    follower whose force rides 425 N (the whole-percent step below it) is at the law's bound,
    and the summary says for how long at a time; 400 N, or a leader's command, is not."""
    t, truth = trajectory([4.0] * 10)
    applied = np.zeros((10, 2, 2))
    applied[2:6, 1, 0] = 425.0  # four samples in a row at the bound
    applied[7, 1, 1] = -425.0  # one more, on the yaw moment
    applied[8, 1, 0] = 400.0  # high, but not at the bound
    applied[:, 0, 0] = 500.0  # the leader's row is not a follower's
    s = summarise(two_boats, "offline", t, truth, {}, None, applied)
    assert s["law_bound"] == {"1": {"fraction": 0.5, "longest_s": pytest.approx(0.4)}}
    assert "law_bound" not in summarise(two_boats, "offline", t, truth, {})


def test_a_follower_that_never_used_its_leader_is_named_in_the_verdict() -> None:
    """A follower whose companion ran but took no leader state (all refused, or none heard)
    commanded no formation: the distances may hold, but the verdict says so. A killed
    companion is an uncontrolled span instead, and says so first."""
    from sitl.summary import mark_uncontrolled

    used = {"p50": 5.0, "p99": 15.0, "max": 100.0, "samples": 2974}
    s: dict[str, Any] = {"constraints_held": True, "leader_age_used_ms": {"1": None, "3": used}}
    mark_uncontrolled(s)
    assert s["followers_never_led"] == [1] and s["all_vessels_controlled"] is True
    assert s["verdict"] == "held, with a follower never led"
    assert s["violations"] == [
        "vessel 1: never used its leader's state (none heard that it could take)"
    ]
    s = {"constraints_held": True, "leader_age_used_ms": {"1": used}}
    mark_uncontrolled(s)
    assert s["verdict"] == "held" and s["followers_never_led"] == []
    s = {
        "constraints_held": True,
        "leader_age_used_ms": {"2": None},
        "uncontrolled": [{"vessel": 3, "from_s": 2.0, "to_s": None}],
    }
    mark_uncontrolled(s)
    assert s["verdict"] == "held, with a vessel uncontrolled" and s["followers_never_led"] == [2]
    s = {"constraints_held": False, "leader_age_used_ms": {"2": None}}
    mark_uncontrolled(s)
    assert s["verdict"] == "VIOLATED"


def test_when_a_vessel_without_its_companion_stopped_thrusting() -> None:
    """From the record: the start of the stretch of no force that lasts to the span's end."""
    from sitl.summary import mark_uncontrolled, thrust_until_s

    t = np.arange(0.0, 5.0, 0.5)  # 0, 0.5, ... 4.5
    applied = np.zeros((t.size, 2))
    applied[:6, 0] = 40.0  # the last setpoint drives to 2.5 s, then nothing
    span = {"vessel": 1, "from_s": 1.0, "to_s": None}
    assert thrust_until_s(span, t, applied) == 3.0
    assert thrust_until_s({**span, "from_s": 3.2}, t, applied) == 3.2  # stopped already
    assert thrust_until_s({**span, "to_s": 2.6}, t, applied) is None  # still thrusting then
    assert thrust_until_s({**span, "from_s": 9.0}, t, applied) is None  # nothing recorded
    applied[:, :] = 0.0
    applied[4, 1] = -3.0  # a yaw moment alone is thrust too
    assert thrust_until_s(span, t, applied) == 2.5
    s: dict[str, Any] = {
        "constraints_held": True,
        "uncontrolled": [{**span, "thrust_until_s": 2.5}, {**span, "thrust_until_s": None}],
    }
    mark_uncontrolled(s)
    assert s["violations"] == [
        "vessel 1: uncontrolled (no companion) from t = 1.00 s to the end; its thrusters "
        "stopped at t = 2.50 s",
        "vessel 1: uncontrolled (no companion) from t = 1.00 s to the end; its thrusters still "
        "drove at its end",
    ]
