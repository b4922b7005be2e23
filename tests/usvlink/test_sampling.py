"""The outer loops' gain per sample (usvlink.control.sampling): the bound the measured tunings
broke at, named per follower and gain."""

from __future__ import annotations

import copy
import random
import tomllib
from pathlib import Path
from typing import Any

import pytest

from usvlink.control.sampling import (
    EULER_BOUND,
    StampWindow,
    held_period_s,
    measured_rate_findings,
    outer_gain_scale,
    outer_gains_per_sample,
    radio_failsafe_warning,
    sampling_warnings,
    scaling_notes,
    setpoint_rate_warning,
    streamed_rate_hz,
)
from usvlink.errors import ScenarioError
from usvlink.scenario import parse_scenario

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def at_rate(name: str, rate_hz: float, cap: float | None = None, uncapped: bool = False) -> Any:
    """A shipped scenario at another control rate; ``cap`` sets
    ``outer_gain_per_sample_max``, ``uncapped`` removes it."""
    doc = copy.deepcopy(tomllib.loads((CONFIGS / name).read_text()))
    doc["controller"]["control_rate_hz"] = rate_hz
    if cap is not None:
        doc["controller"]["outer_gain_per_sample_max"] = cap
    if uncapped:
        doc["controller"].pop("outer_gain_per_sample_max", None)
    return parse_scenario(doc)


def test_gain_per_sample_is_the_funnel_slope_times_the_gain_times_the_period() -> None:
    """Pair 1-0 of the paper: k1 = 10 over rhoU + rhoL = 0.2 m, k3 = 5 over rho3 = 0.1 rad."""
    gains = {g.key: g.per_sample for g in outer_gains_per_sample(at_rate("paper_case2.toml", 200))}
    assert gains["vessel[1].gains.k_distance"] == pytest.approx(10 * 4 / 0.2 / 200)
    assert gains["vessel[1].gains.k_heading"] == pytest.approx(5 * 2 / 0.1 / 200)
    assert gains["vessel[3].gains.k_distance"] == pytest.approx(5 * 4 / 0.2 / 200)
    # the leader has no outer loops
    assert not any(k.startswith("vessel[0].") for k in gains)


@pytest.mark.parametrize(
    ("name", "rate_hz", "warned"),
    [
        # the paper's tuning at its own rate, and at 50 Hz where it breaks (docs/controller.md)
        ("paper_case2.toml", 200.0, set()),
        (
            "paper_case2.toml",
            50.0,
            {f"vessel[{k}].gains.{g}" for k in (1, 2) for g in ("k_distance", "k_heading")}
            | {"vessel[3].gains.k_distance"},
        ),
        # ours holds at 20 Hz (K T = 1.25); at 10 Hz its cap scales the gains down instead
        ("realistic_case2.toml", 20.0, set()),
        ("realistic_case2.toml", 10.0, set()),
    ],
)
def test_warnings_name_the_loops_at_or_past_the_euler_bound(
    name: str, rate_hz: float, warned: set[str]
) -> None:
    scenario = at_rate(name, rate_hz)
    check_warnings(scenario, rate_hz, warned)


def test_without_its_cap_our_tuning_is_past_the_bound_at_10_hz() -> None:
    """The distance loops of pairs 1-0 and 2-0 at K T = 2.5, which broke seeds 1-3."""
    scenario = at_rate("realistic_case2.toml", 10.0, uncapped=True)
    check_warnings(scenario, 10.0, {"vessel[1].gains.k_distance", "vessel[2].gains.k_distance"})


def check_warnings(scenario: Any, rate_hz: float, warned: set[str]) -> None:
    found = sampling_warnings(scenario)
    assert {key for key, _ in found} == warned
    for key, why in found:
        per_sample = {g.key: g.per_sample for g in outer_gains_per_sample(scenario)}[key]
        assert per_sample >= EULER_BOUND - 1e-9
        assert f"{per_sample:.2f}" in why and f"{rate_hz:g} Hz" in why
    # one companion asks for its own vessel's loops only
    for k, vessel in enumerate(scenario.vessels):
        own = {key for key, _ in sampling_warnings(scenario, vessel.id)}
        assert own == {key for key in warned if key.startswith(f"vessel[{k}].")}


def test_the_simulator_commands_print_the_warnings(capsys: pytest.CaptureFixture[str]) -> None:
    from sitl.cli import warn_sampling
    from sitl.scenario import load_world

    world = load_world(CONFIGS / "realistic_case2.toml")
    warn_sampling(world)
    assert capsys.readouterr().err == ""
    ten = world.variant({"controller.control_rate_hz": 10.0, "sim.log_rate_hz": 10.0})
    warn_sampling(ten)
    err = capsys.readouterr().err
    assert "note: vessel[1].gains: k_distance, k_bearing and k_heading scaled by 0.500" in err
    assert "warning" not in err
    warn_sampling(ten.variant({"controller.outer_gain_per_sample_max": None}))
    err = capsys.readouterr().err
    assert "warning: vessel[1].gains.k_distance: the distance loop corrects 2.50" in err
    # an autopilot loop that cannot stream at the control rate
    warn_sampling(world.variant({"sim.autopilot.params": {"SCHED_LOOP_RATE": 50}}))
    err = capsys.readouterr().err
    assert "warning: sim.autopilot.params.SCHED_LOOP_RATE: at 50 Hz the autopilots send " in err
    assert "ODOMETRY every 25 ms on 20 ms loop ticks (20 and 40 ms apart), 40 Hz on average" in err
    # fast enough but not a whole number of ticks: uneven
    warn_sampling(world.variant({"sim.autopilot.params": {"SCHED_LOOP_RATE": 63}}))
    err = capsys.readouterr().err
    assert "every 20 ms on 15.873 ms loop ticks (15.87 and 31.75 ms apart), 50 Hz" in err
    assert "sitl offline samples the same on its physics steps" in err
    warn_sampling(world.variant({"sim.autopilot.params": {"SCHED_LOOP_RATE": 100}}))
    assert capsys.readouterr().err == ""


def test_setpoints_faster_than_rover_reads_them_are_warned_of(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """Rover reads MANUAL_CONTROL at 50 Hz (``Rover::read_radio``): at 50 Hz and below nothing
    is said; the paper's 200 Hz is, as a warning where the simulated autopilots read as Rover
    does and as a note where they read each setpoint on arrival, as the paper's file has them."""
    from sitl.cli import warn_sampling
    from sitl.scenario import load_world

    assert setpoint_rate_warning(at_rate("realistic_case2.toml", 50.0)) is None
    key, why = setpoint_rate_warning(at_rate("paper_case2.toml", 200.0)) or ("", "")
    assert key == "controller.control_rate_hz"
    assert "Rover reads its RC input" in why and "about 1 in 4, and each is held 20 ms" in why
    assert "about 1 in 2" in (setpoint_rate_warning(at_rate("paper_case2.toml", 100.0)) or "")[1]
    paper = load_world(CONFIGS / "paper_case2.toml")
    warn_sampling(paper)
    err = capsys.readouterr().err
    assert err.startswith("note: controller.control_rate_hz: the simulated autopilots read ")
    assert "warning" not in err
    warn_sampling(paper.variant({"sim.autopilot.rc_input": "scheduled"}))
    assert "warning: controller.control_rate_hz: setpoints at 200 Hz" in capsys.readouterr().err


def test_setpoints_too_seldom_for_rovers_radio_failsafe_are_warned_of(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """One setpoint per sample below 2 Hz: Rover's radio failsafe (``RC_FS_TIMEOUT``, 1 s by
    default) would find its RC input lost between them."""
    from sitl.cli import warn_sampling
    from sitl.scenario import load_world

    assert radio_failsafe_warning(at_rate("realistic_case2.toml", 2.0)) is None
    key, why = radio_failsafe_warning(at_rate("realistic_case2.toml", 1.0)) or ("", "")
    assert key == "controller.control_rate_hz"
    assert why.startswith("setpoints at 1 Hz, 1 s apart, but ArduPilot Rover's radio failsafe")
    slow = load_world(CONFIGS / "realistic_case2.toml").variant(
        {"controller.control_rate_hz": 1.0, "sim.log_rate_hz": 1.0}
    )
    warn_sampling(slow)
    assert "warning: controller.control_rate_hz: setpoints at 1 Hz" in capsys.readouterr().err


def test_the_cap_scales_the_three_outer_gains_by_one_factor() -> None:
    """At 10 Hz, pair 1-0's distance loop would remove 2.5 of its error per sample: with the
    cap at 1.25 its k1, k2 and k3 are halved, its inner gains kept; pair 3-2 (K T = 1.25)
    keeps all of its own."""
    from usvlink.control.build import follower_params

    scenario = at_rate("realistic_case2.toml", 10.0)
    assert outer_gain_scale(scenario, 1) == pytest.approx(0.5)
    assert outer_gain_scale(scenario, 3) == 1.0
    raw = scenario.vessel(1).follower.gains
    p = follower_params(scenario, 1)
    assert (p.k_distance, p.k_bearing, p.k_heading) == pytest.approx(
        (raw.k_distance / 2, raw.k_bearing / 2, raw.k_heading / 2)
    )
    assert (p.k_surge, p.k_sway, p.k_yaw_rate) == (raw.k_surge, raw.k_sway, raw.k_yaw_rate)
    per_sample = {g.key: g.per_sample for g in outer_gains_per_sample(scenario)}
    assert per_sample["vessel[1].gains.k_distance"] == pytest.approx(1.25)
    assert [k for k, _ in scaling_notes(scenario)] == ["vessel[1].gains", "vessel[2].gains"]
    # at its own 50 Hz nothing is scaled: the parameters are the file's to the bit
    fifty = at_rate("realistic_case2.toml", 50.0)
    assert all(outer_gain_scale(fifty, v) == 1.0 for v in (1, 2, 3))
    assert follower_params(fifty, 1).k_distance == fifty.vessel(1).follower.gains.k_distance
    assert scaling_notes(fifty) == []


def test_the_cap_is_judged_at_the_hold_the_stream_gives() -> None:
    """At 50 Hz asked, a Rover at SCHED_LOOP_RATE 50 holds commands up to 40 ms: the shipped
    gains are still inside the cap there (K1 T = 1.0), so nothing changes; gains twice as
    stiff would remove 2.0 of the error per 40 ms hold, and are scaled to the cap for it
    (not at the 20 ms the file asks for, where they are at 1.0)."""
    from usvlink.control.build import follower_params

    fifty = at_rate("realistic_case2.toml", 50.0)
    assert follower_params(fifty, 1, 0.04).k_distance == fifty.vessel(1).follower.gains.k_distance
    assert follower_params(fifty, 1, 0.04).sample_period_s == 0.04
    doc = tomllib.loads((CONFIGS / "realistic_case2.toml").read_text())
    k1 = 2 * doc["vessel"][1]["gains"]["k_distance"]
    doc["vessel"][1]["gains"]["k_distance"] = k1
    stiff = parse_scenario(doc)
    assert follower_params(stiff, 1).k_distance == k1
    assert follower_params(stiff, 1, 0.04).k_distance == pytest.approx(k1 * 1.25 / 2)


@pytest.mark.parametrize("cap", [0.0, 2.0, 3.0])
def test_a_cap_at_or_past_the_bound_is_refused_by_key(cap: float) -> None:
    with pytest.raises(ScenarioError, match=r"controller\.outer_gain_per_sample_max"):
        at_rate("realistic_case2.toml", 50.0, cap=cap)


def test_a_measured_rate_short_of_the_asked_one_is_named_with_what_it_breaks() -> None:
    """What a companion logs when its autopilot streams slower than it asked."""
    scenario = at_rate("realistic_case2.toml", 50.0)
    assert measured_rate_findings(scenario, 1, 49.0) == []  # within 10 %
    (shortfall,) = measured_rate_findings(scenario, 1, 40.0)
    assert "ODOMETRY arrives at 40.0 Hz where 50 Hz was asked" in shortfall
    # at 8 Hz the distance loop of 1-0 would reach 2 per sample: the cap scales it for the
    # hold, so only the shortfall is said; without the cap it is named too
    assert len(measured_rate_findings(scenario, 1, 8.0)) == 1
    found = measured_rate_findings(at_rate("realistic_case2.toml", 50.0, uncapped=True), 1, 8.0)
    assert len(found) == 2 and found[1].startswith("vessel[1].gains.k_distance: ")
    # a loop already past the bound at the asked rate was warned at the start, not again
    paper = at_rate("paper_case2.toml", 50.0)
    assert len(measured_rate_findings(paper, 1, 40.0)) == 1


def test_the_streamed_rate_counts_loop_ticks_at_their_mean_and_leaves_gaps_out() -> None:
    ticks = [0.0]
    for k in range(200):
        ticks.append(ticks[-1] + (0.04 if k % 4 == 3 else 0.02))
    assert streamed_rate_hz(ticks) == pytest.approx(40.0, rel=0.01)
    regular = [k / 50 for k in range(100)]
    assert streamed_rate_hz(regular) == pytest.approx(50.0)
    # a 2 s silence in the middle (an autopilot reboot, a cable) does not lower it
    gapped = regular[:50] + [t + 2.0 for t in regular[50:]]
    assert streamed_rate_hz(gapped) == pytest.approx(50.0)
    assert streamed_rate_hz([]) == streamed_rate_hz([1.0]) == streamed_rate_hz([1.0, 1.0]) == 0.0


def loop_ticks(count: int) -> list[float]:
    """ODOMETRY asked for at 50 Hz from a Rover at SCHED_LOOP_RATE 50: 20, 20, 20, 40 ms apart,
    stamped in whole microseconds."""
    stamps, t = [], 0.0
    for k in range(count):
        stamps.append(round(t * 1e6) * 1e-6)
        t += 0.04 if k % 4 == 3 else 0.02
    return stamps


def test_the_hold_is_the_streams_long_interval_not_a_lost_sample_or_a_gap() -> None:
    """The authority limit's T: the 40 ms of a 50 Hz loop's pattern; the control period for a
    regular stream (whole-microsecond stamps included), for one lost sample in the window and
    across a silence."""
    assert held_period_s(loop_ticks(200), 0.02) == pytest.approx(0.04, abs=1e-9)
    regular = [round(k * 5000) * 1e-6 for k in range(200)]  # 200 Hz
    assert held_period_s(regular, 0.005) == 0.005
    one_lost = regular[:90] + regular[91:]
    assert held_period_s(one_lost, 0.005) == 0.005
    gapped = regular[:100] + [t + 2.0 for t in regular[100:]]
    assert held_period_s(gapped, 0.005) == 0.005
    # every other sample lost: the stream is 100 Hz, each command held 10 ms
    assert held_period_s(regular[::2], 0.005) == pytest.approx(0.01, abs=1e-9)
    # a stream faster than the control rate is held no shorter than the control period
    assert held_period_s(regular, 0.02) == 0.02
    assert held_period_s([], 0.02) == held_period_s([1.0], 0.02) == 0.02


def test_the_hold_judge_keeps_its_window_as_interval_counts() -> None:
    """Fed one stamp at a time, as a companion feeds it, the judge gives at every sample the
    hold of its newest 200 stamps: a stream that turns from 20 ms to the 20/40 ms pattern and
    back is judged 20, then 40, then 20 ms again once the pattern has left the window."""
    stamps = [k * 20_000 for k in range(300)]
    t = stamps[-1]
    for k in range(300):
        t += 40_000 if k % 4 == 3 else 20_000
        stamps.append(t)
    for _ in range(300):
        t += 20_000
        stamps.append(t)
    judge = StampWindow()
    seen = []
    for n, stamp in enumerate(stamps):
        judge.add(stamp)
        hold = judge.hold_s(0.02)
        assert hold == held_period_s([s * 1e-6 for s in stamps[max(0, n - 199) : n + 1]], 0.02)
        if not seen or seen[-1] != hold:
            seen.append(hold)
    assert seen == [0.02, 0.04, 0.02]
    assert len(judge) == 200
    judge.clear()
    assert len(judge) == 0 and judge.hold_s(0.02) == 0.02


def test_the_hold_judge_answers_as_a_fresh_window_over_a_jittery_stream_with_gaps() -> None:
    """The judge keeps its last answer while the intervals' multiset stays (a regular stream's
    new interval is the one leaving the window); over a stream of regular runs, jitter and
    silences its rate and hold at every stamp are a fresh window's of the same stamps."""
    rng = random.Random(7)
    stamps, t = [], 0
    for k in range(900):
        if k % 150 < 60:
            t += 20_000  # a regular run: the multiset unchanged once the window is full
        elif k % 97 == 0:
            t += 1_500_000  # a silence: a gap, left out
        else:
            t += rng.choice((20_000, 40_000, 19_000, 21_000))
        stamps.append(t)
    judge = StampWindow(50)
    for n, stamp in enumerate(stamps):
        judge.add(stamp)
        fresh = StampWindow(50)
        for s in stamps[max(0, n - 49) : n + 1]:
            fresh.add(s)
        assert judge.hold_s(0.02) == fresh.hold_s(0.02)
        assert judge.rate_hz() == fresh.rate_hz()
