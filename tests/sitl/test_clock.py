"""The pacer on an injected clock: no sleeping, no wall-clock assertions."""

from __future__ import annotations

import pytest

from sitl.clock import Pacer, Ticks, steps_until


class FakeClock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def test_real_time_and_sped_up() -> None:
    clock = FakeClock()
    pacer = Pacer(speedup=4.0, clock=clock)
    pacer.start(0.0)
    clock.now += 0.05
    assert pacer.target_s(0.0) == pytest.approx(0.2)
    assert pacer.wait_s(0.4) == pytest.approx(0.05)
    assert pacer.wait_s(0.1) == 0.0
    assert pacer.target_s(0.0, limit_s=0.1) == pytest.approx(0.1)


def test_falling_behind_moves_the_origin_and_counts() -> None:
    clock = FakeClock()
    pacer = Pacer(speedup=1.0, max_lag_s=0.25, clock=clock)
    pacer.start(10.0)
    clock.now += 2.0  # the loop stalled for 2 s
    assert pacer.target_s(10.0) == pytest.approx(10.25)
    assert pacer.lag_events == 1
    # from then on, wall time maps onto the new origin: no burst to catch up
    clock.now += 0.1
    assert pacer.target_s(10.25) == pytest.approx(10.35)
    assert pacer.lag_events == 1


def test_speedup_must_be_positive() -> None:
    with pytest.raises(ValueError):
        Pacer(speedup=0.0)


def test_ticks_land_on_their_grid_where_a_running_sum_slips() -> None:
    """3071 periods of 5 ms: summed, 15.355000000001 s, and the next physics step is 15.356 s;
    as anchor + n x period, 15.355 s, on its own 1 ms step."""
    ticks, total = Ticks(0.005), 0.0
    for _ in range(3071):
        ticks.advance()
        total += 0.005
    assert ticks.next_s == 15.355
    assert steps_until(15.350, ticks.next_s, 0.001) == 5
    assert total != 15.355  # what the schedules did before
    assert ticks.restart(20.0) == 20.005 and ticks.due(20.005) and not ticks.due(20.004)
