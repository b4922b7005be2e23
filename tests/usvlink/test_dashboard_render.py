"""The dashboard's pure parts: snapshots, events, and renders on a fixed-width Console."""

from __future__ import annotations

from dashhelpers import fleet, render, replace_vessel, style_of

from usvlink.dashboard.model import (
    AlarmLog,
    FleetSnapshot,
    MavlinkView,
    Severity,
    active_alarms,
    alarms,
    events_between,
)
from usvlink.dashboard.render import distance_bar, events_panel


def test_a_healthy_fleet_renders_every_vessel() -> None:
    snap = fleet()
    text, _ = render(snap)
    assert "paper_case2" in text and "t = 42.5 s" in text and "RUNNING" in text
    row = next(line for line in text.splitlines() if "1>0" in line)
    for needle in ("MANUAL", "ARMED", "ok", "0.01s", "4.02 m", "200Hz", "1.2"):
        assert needle in row, needle
    assert "AUTO" in text
    assert "alarms 0" in text
    assert alarms(snap) == 0


def test_lost_link_is_marked_and_counted() -> None:
    snap = replace_vessel(fleet(), 2, link="LINK_LOST", leader_age_s=0.9, in_radio_range=False)
    text, console = render(snap)
    row = next(line for line in text.splitlines() if "2>0" in line)
    assert "LINK LOST" in row and "0.90s" in row and "OUT" in row
    assert "red" in style_of(console, snap, "LINK LOST")
    assert alarms(snap) == 1


def test_distance_beyond_l_is_in_the_alarm_colour() -> None:
    snap = replace_vessel(fleet(), 1, distance_m=10.5)
    text, console = render(snap)
    assert "10.50 m" in text
    assert "bold red" in style_of(console, snap, "10.50 m")
    assert "green" in style_of(console, snap, " 5.00 m")
    assert alarms(snap) == 1


def test_events_listed_for_mode_changes_failsafe_link_and_constraints() -> None:
    before = fleet()
    after = replace_vessel(
        before,
        1,
        mavlink=MavlinkView(0.3, 240.0, 0.0, "HOLD", True, True),
        link="LINK_LOST",
        distance_m=1.2,
        outside=1,
    )
    log = AlarmLog()
    log.update(before, 42.0)
    events = events_between(before, after) + log.update(after, 42.5)
    joined = "\n".join(events)
    for needle in (
        "mode MANUAL -> HOLD",
        "FAILSAFE",
        "link to leader lost",
        "funnel",
        "outside (R_m, L)",
    ):
        assert needle in joined, needle
    snap = FleetSnapshot(**{**after.__dict__, "events": tuple(events)})
    text, _ = render(snap)
    assert "vessel 1: FAILSAFE" in text
    assert events_between(after, after) == [] and log.update(after, 43.0) == []


def test_narrow_terminal_drops_columns_but_keeps_the_essentials() -> None:
    snap = replace_vessel(fleet(), 1, distance_m=10.5)
    text, _ = render(snap, width=80)
    assert "10.50 m" in text and "ok" in text
    heading = next(line for line in text.splitlines() if "USV" in line)
    assert "tau_u" not in heading and "hidden: " in text  # dropped whole, and said so
    assert max(len(line) for line in text.splitlines()) <= 80


def test_distance_bar() -> None:
    assert distance_bar(1.5, 1.5, 10.0) == "[|-------]"
    assert distance_bar(10.0, 1.5, 10.0) == "[-------|]"
    assert distance_bar(99.0, 1.5, 10.0) == "[-------|]"


def test_a_funnel_left_is_an_alarm_the_header_counts() -> None:
    """One alarm model: the row, the header's count and the events agree."""
    before = fleet()
    after = replace_vessel(before, 1, funnel_margin=-1.17)
    assert [a.kind for a in active_alarms(after)] == ["funnel"]
    text, console = render(FleetSnapshot(**{**after.__dict__, "alarm_count": alarms(after)}))
    assert "alarms 1" in text and "-1.17" in text
    assert "red" in style_of(console, after, ">0")  # vessel 1's id in the alarm colour
    log = AlarmLog()
    log.update(before, 0.0)
    assert [e.split(": ", 1)[1] for e in log.update(after, 1.0)] == ["left a formation funnel"]
    log.update(before, 2.0)
    assert [e.split(": ", 1)[1] for e in log.update(before, 3.0)] == ["back in the funnels"]


def test_every_alarm_kind_is_counted_once() -> None:
    snap = replace_vessel(
        fleet(),
        1,
        mavlink=MavlinkView(None, 0.0, None, "HOLD", True, True),
        link="LINK_LOST",
        distance_m=1.2,
        obstacle_distance_m=1.0,
        outside=1,
        alive=False,
    )
    kinds = sorted(a.kind for a in active_alarms(snap))
    assert kinds == sorted(
        ["distance", "obstacle", "funnel", "link", "heartbeat", "failsafe", "companion"]
    )
    assert alarms(snap) == 7
    waiting = FleetSnapshot(**{**snap.__dict__, "run_state": "WAITING"})
    assert "companion" not in {a.kind for a in active_alarms(waiting)}  # not started yet


def test_events_show_newest_first() -> None:
    events = tuple(f"{t:7.2f}s vessel 1: event {t}" for t in range(40))
    text, _ = render(FleetSnapshot(**{**fleet().__dict__, "events": events}), height=30)
    lines = [line for line in text.splitlines() if "event " in line]
    assert "event 39" in lines[0]  # the newest on top, however many there are
    assert all("event 0 " not in line for line in lines)  # the oldest scrolled off


def test_an_alarm_log_holds_a_flapping_alarm_and_knows_since_when() -> None:
    """Raised at once; cleared only after a second without it; its since kept."""
    ok, out = fleet(), replace_vessel(fleet(), 1, funnel_margin=-0.2)
    log = AlarmLog()
    assert log.update(ok, 10.0) == []
    assert [e.split(": ", 1)[1] for e in log.update(out, 10.2)] == ["left a formation funnel"]
    assert log.update(ok, 10.4) == [] and log.count() == 1  # back for 0.2 s: still raised
    assert log.update(out, 10.6) == []  # out again: no second "left"
    assert log.oldest_since() == 10.2
    assert log.update(ok, 10.8) == [] and log.count() == 1
    cleared = log.update(ok, 11.9)  # gone for 1.1 s
    assert [e.split(": ", 1)[1] for e in cleared] == ["back in the funnels"] and log.count() == 0
    snap = FleetSnapshot(**{**out.__dict__, "alarm_count": 1, "alarm_since_s": 10.2})
    text, _ = render(snap)
    assert "alarms 1 (oldest since 10.2 s)" in text


def test_a_follower_near_a_bound_is_a_warning_not_an_alarm() -> None:
    """1.8 m from its leader (0.3 m above R_m = 1.5): one warning; the header counts it apart
    from the alarms, the id keeps its colour, the event is in the warning colour and clears
    once the follower is clear again (after the hold)."""
    ok = fleet()
    near = replace_vessel(ok, 1, distance_m=1.8)
    assert alarms(near) == 0 and alarms(near, Severity.WARNING) == 1
    (warning,) = active_alarms(near)
    assert (warning.vessel_id, warning.kind, warning.severity) == (1, "near", Severity.WARNING)
    log = AlarmLog()
    raised = log.update(near, 20.0)
    assert [e.split(": ", 1)[1] for e in raised] == ["near a bound"]
    assert log.count() == 0 and log.count(Severity.WARNING) == 1
    assert log.oldest_since() is None  # the header's "since" is the alarms'
    shown = FleetSnapshot(
        **{**near.__dict__, "events": tuple(raised), "warning_count": 1, "alarm_count": 0}
    )
    text, console = render(shown)
    assert "alarms 0" in text and "warnings 1" in text
    event_styles = [
        str(seg.style)
        for line in console.render_lines(events_panel(shown), console.options)
        for seg in line
        if "near a bound" in seg.text
    ]
    assert event_styles and all("yellow" in st for st in event_styles)
    assert "red" not in style_of(console, shown, ">0")  # vessel 1, the first follower
    # across the bound it is an alarm instead, never both
    crossed = replace_vessel(ok, 1, distance_m=1.4)
    assert [a.severity for a in active_alarms(crossed)] == [Severity.ALARM]
    log.update(ok, 20.5)
    cleared = log.update(ok, 21.6)
    assert [e.split(": ", 1)[1] for e in cleared] == ["clear of the bounds"]


def test_telemetry_slower_than_asked_is_a_warning_colour() -> None:
    """A companion that found its ODOMETRY slower than it asked (a Rover at its default
    SCHED_LOOP_RATE) shows its measured rate in the warning colour."""
    snap = replace_vessel(fleet(), 1, loop_rate_hz=40.1, loop_rate_short=True)
    text, console = render(snap)
    row = next(line for line in text.splitlines() if "1>0" in line)
    assert "40Hz" in row
    assert "yellow" in style_of(console, snap, "40Hz")
    assert "yellow" not in style_of(console, snap, "200Hz")


def test_autopilot_parameters_that_change_the_setpoints_are_a_warning() -> None:
    """A companion that found its autopilot's MOT_SLEWRATE and PILOT_STEER_TYPE changing its
    setpoints puts a warning with their names in the alarm panel, not an alarm."""
    snap = replace_vessel(fleet(), 2, param_findings=("MOT_SLEWRATE", "PILOT_STEER_TYPE"))
    (alarm,) = [a for a in active_alarms(snap) if a.kind == "params"]
    assert alarm.vessel_id == 2 and alarm.severity == Severity.WARNING
    assert (alarms(snap), alarms(snap, Severity.WARNING)) == (0, 1)
    (raised,) = AlarmLog().update(snap, 10.0)
    assert raised.endswith("change its setpoints: MOT_SLEWRATE, PILOT_STEER_TYPE"), raised


def test_a_long_command_hold_is_a_warning_colour_and_the_first_to_go() -> None:
    """A companion whose stream holds commands 40 ms where the control period is 5 ms shows
    the hold in the warning colour; on a narrower terminal that column goes before any other."""
    snap = replace_vessel(fleet(), 1, hold_ms=40.0, hold_long=True)
    snap = replace_vessel(snap, 2, hold_ms=5.0)
    text, console = render(snap, width=140)
    heading = next(line for line in text.splitlines() if "USV" in line)
    assert "hold" in heading
    assert "40ms" in next(line for line in text.splitlines() if "1>0" in line)
    assert "yellow" in style_of(console, snap, "40ms", width=140)
    assert "yellow" not in style_of(console, snap, " 5ms", width=140)
    narrow, _ = render(snap, width=100)
    heading = next(line for line in narrow.splitlines() if "USV" in line)
    assert "hold" not in heading and "p99" not in heading
