"""Telemetry schedules on simulated time (RateTable), pure."""

from __future__ import annotations

import itertools
import math

import pytest

from sitl.autopilot.streams import DATA_STREAMS, TELEMETRY_MESSAGES, RateTable
from sitl.clock import steps_until
from usvlink.mavlink.codec import MAV


def count(table: RateTable, seconds: float, dt: float = 0.001) -> dict[str, int]:
    out: dict[str, int] = {}
    for k in range(round(seconds / dt)):
        for name in table.due(k * dt):
            out[name] = out.get(name, 0) + 1
    return out


def test_each_message_at_its_rate() -> None:
    table = RateTable({"HEARTBEAT": 1.0, "ODOMETRY": 200.0, "ATTITUDE": 10.0})
    got = count(table, 10.0)
    assert got == {"HEARTBEAT": 10, "ODOMETRY": 2000, "ATTITUDE": 100}


def test_next_due_is_the_earliest() -> None:
    table = RateTable({"HEARTBEAT": 1.0, "ATTITUDE": 4.0})
    assert set(table.due(0.0)) == {"HEARTBEAT", "ATTITUDE"}
    assert table.next_due_s() == pytest.approx(0.25)
    assert table.due(0.2) == []


def test_no_burst_after_a_gap() -> None:
    """A loop that stalls gets one message per name, not the backlog."""
    table = RateTable({"ODOMETRY": 100.0})
    table.due(0.0)
    assert table.due(5.0) == ["ODOMETRY"]
    assert table.due(5.005) == []
    assert table.due(5.01) == ["ODOMETRY"]


def test_set_interval_stop_and_restore() -> None:
    table = RateTable({"ATTITUDE": 10.0})
    table.set_interval("ODOMETRY", 0.02, 1.0)
    assert table.rate_hz("ODOMETRY") == pytest.approx(50.0)
    table.set_interval("ATTITUDE", math.inf, 1.0)
    assert table.rate_hz("ATTITUDE") == 0.0
    assert "ATTITUDE" not in count(table, 2.0)
    table.set_interval("ATTITUDE", None, 2.0)  # back to the default
    assert table.rate_hz("ATTITUDE") == pytest.approx(10.0)


def test_request_data_stream_groups_as_ardupilot() -> None:
    table = RateTable({})
    table.request_stream(int(MAV.MAV_DATA_STREAM_POSITION), 4.0, True, 0.0)
    assert table.rate_hz("GLOBAL_POSITION_INT") == table.rate_hz("LOCAL_POSITION_NED") == 4.0
    table.request_stream(int(MAV.MAV_DATA_STREAM_ALL), 0.0, False, 0.0)
    assert all(table.rate_hz(n) == 0.0 for n in DATA_STREAMS[int(MAV.MAV_DATA_STREAM_ALL)])
    assert set(DATA_STREAMS[int(MAV.MAV_DATA_STREAM_ALL)]) <= set(TELEMETRY_MESSAGES)


def test_the_same_interval_again_keeps_the_schedule() -> None:
    """A companion repeats its SET_MESSAGE_INTERVAL every few seconds; as in ArduPilot the
    stream keeps its phase (a new interval, or HEARTBEAT, starts one interval from now)."""
    table = RateTable({"HEARTBEAT": 1.0})
    table.set_interval("ODOMETRY", 0.005, 0.0)
    table.set_interval("ODOMETRY", 0.005, 0.0913)  # again, between two samples
    due = [k for k in range(1000) if "ODOMETRY" in table.due(k * 0.001)]
    assert all(k % 5 == 0 for k in due) and len(due) == 199  # 5 ms .. 995 ms
    table.set_interval("ODOMETRY", 0.01, 1.0012)  # a new interval: from now
    assert table.next_due_s() == pytest.approx(1.0, abs=1e-9)  # HEARTBEAT still on its own
    due = [k for k in range(1001, 1100) if "ODOMETRY" in table.due(k * 0.001)]
    assert due[0] == 1012 and due[1] == 1022
    table.set_interval("HEARTBEAT", 1.0, 1.5)
    assert [k for k in range(1100, 3000) if "HEARTBEAT" in table.due(k * 0.001)] == [2500]


def test_float_sums_do_not_slip_a_sample() -> None:
    """Simulated time is steps * dt and a schedule is a sum of intervals: the two differ in
    the last bit, and a sample due "now" must not wait for the next physics step."""
    table = RateTable({"ODOMETRY": 200.0})
    due = [k for k in range(20_000) if table.due(k * 0.001)]
    assert all(k % 5 == 0 for k in due) and len(due) == 4000


@pytest.mark.parametrize("rate_hz", [200.0, 50.0, 30.0])
def test_the_simulator_steps_keep_every_sample_on_its_physics_step(rate_hz: float) -> None:
    """The simulator jumps from due instant to due instant in whole 1 ms steps (``steps_until``,
    as ``sitl.run`` does). Over 10 simulated minutes every sample lands on the step nearest
    its anchor + n * interval: a running sum of intervals and a tolerance in steps once let a
    200 Hz stream slip one step at 15.356 s, and the next sample then came 4 ms later."""
    dt = 0.001
    table = RateTable({"ODOMETRY": rate_hz})
    steps, sent = 0, []
    while steps * dt < 600.0:
        if table.due(steps * dt):
            sent.append(steps)
        steps += max(1, steps_until(steps * dt, table.next_due_s(), dt))
    expected = [math.ceil(n / rate_hz / dt - 1e-6) for n in range(len(sent))]
    assert sent == expected
    assert len(sent) == math.ceil(600.0 * rate_hz)


def sends_ms(table: RateTable, seconds: float, dt: float = 0.001) -> list[int]:
    """The milliseconds at which ODOMETRY goes out, stepping as the simulator does."""
    steps, sent = 0, []
    while steps * dt < seconds:
        if "ODOMETRY" in table.due(steps * dt):
            sent.append(steps)
        steps += max(1, steps_until(steps * dt, table.next_due_s(), dt))
    return sent


def test_rovers_default_loop_caps_50_hz_odometry_at_40_hz_on_its_ticks() -> None:
    """ArduPilot's GCS_MAVLINK::cap_message_interval at SCHED_LOOP_RATE 50 (Rover's default):
    a 20 ms interval is below 0.8 x the 20 ms loop, so it becomes 25 ms; update_send runs once
    per loop tick and keeps the due times on a regular clock, so the intervals are 20, 20, 20,
    40 ms, repeating: 40 Hz on average, never 50. (A new interval starts one interval after the
    request, at 25 ms: the first send is on the 40 ms tick.)"""
    table = RateTable({}, loop_rate_hz=50)
    table.set_interval("ODOMETRY", 0.02, 0.0)
    sent = sends_ms(table, 10.0)
    gaps = [b - a for a, b in itertools.pairwise(sent)]
    assert all(ms % 20 == 0 for ms in sent)  # on the loop's ticks
    assert sent[0] == 40 and gaps[:8] == [20, 20, 20, 40, 20, 20, 20, 40]
    assert set(gaps) == {20, 40}
    assert len(sent) == 399  # due every 25 ms from 25 ms to 9.975 s: 40 Hz
    assert table.rate_hz("ODOMETRY") == pytest.approx(50.0)  # what was asked (SRn_ keeps it)


@pytest.mark.parametrize(
    ("loop_hz", "rate_hz"), [(100, 50.0), (400, 200.0), (400, 50.0), (50, 25.0), (50, 10.0)]
)
def test_a_rate_within_the_loops_cap_keeps_its_exact_schedule(loop_hz: int, rate_hz: float) -> None:
    """Below 0.8 x the loop rate, with the interval a whole number of ticks, the loop changes
    nothing: the same sends as an autopilot without one."""
    loop = RateTable({"ODOMETRY": rate_hz}, loop_rate_hz=loop_hz)
    free = RateTable({"ODOMETRY": rate_hz})
    assert sends_ms(loop, 20.0) == sends_ms(free, 20.0)


def test_an_interval_between_ticks_waits_for_the_next_tick() -> None:
    """30 Hz on a 100 Hz loop: each 33.3 ms due time goes out at the tick after it, and the
    regular clock keeps the average at 30 Hz (intervals of 30 and 40 ms)."""
    table = RateTable({"ODOMETRY": 30.0}, loop_rate_hz=100)
    sent = sends_ms(table, 30.0)
    gaps = {b - a for a, b in itertools.pairwise(sent)}
    assert all(ms % 10 == 0 for ms in sent) and gaps == {30, 40}
    assert len(sent) == 900


@pytest.mark.parametrize("loop_hz", [50, 63, 300, 400])
def test_the_vectorised_ticks_are_the_scalar_ones(loop_hz: int) -> None:
    """``sitl offline`` finds its samples' ticks all at once (``LoopClock.ticks_at_or_after``):
    the same floats as the endpoint's one at a time, on and between ticks, over 200 s."""
    import numpy as np

    from sitl.autopilot.streams import LoopClock

    loop = LoopClock(loop_hz)
    times = np.concatenate([np.arange(1, 40_001) * 0.005, np.arange(1, 10_001) * 0.02])
    many = loop.ticks_at_or_after(times)
    assert [float(t) for t in many] == [loop.tick_at_or_after(float(t)) for t in times]
