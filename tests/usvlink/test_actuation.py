"""The actuation delay a companion estimates from its own clock and the samples' stamps."""

from __future__ import annotations

import pytest

from usvlink.companion.actuation import RATE_BASELINE_S, ActuationDelay


def stream(d: ActuationDelay, rate: float, seconds: float, period_s: float = 0.005) -> float:
    """Samples every ``period_s`` of the autopilot's clock, taken ``rate`` times slower on the
    companion's; the companion's time at which it took the last."""
    n = round(seconds / period_s)
    for k in range(n + 1):
        d.add(10.0 + k * period_s, 500.0 + k * period_s / rate)
    return 500.0 + n * period_s / rate


def test_sent_at_once_only_the_unseen_share_is_assumed() -> None:
    d = ActuationDelay(unseen_s=0.0005, max_s=0.02)
    assert d.delay_s(123.0, 123.0) == 0.0005


def test_the_companions_own_time_counts_at_the_clocks_rate() -> None:
    """A paced simulator at speed-up 2: 1 ms of the companion's time is 2 ms of the
    autopilot's, once the samples span the baseline; before it, the clocks are taken as
    equal."""
    d = ActuationDelay(unseen_s=0.0005, max_s=0.02)
    early = stream(d, 2.0, 0.9 * RATE_BASELINE_S * 2.0)
    assert d.rate == 1.0
    assert d.delay_s(early, early + 0.001) == pytest.approx(0.0015)
    last = stream(d, 2.0, 4.0)
    assert d.rate == pytest.approx(2.0)
    assert d.delay_s(last, last + 0.001) == pytest.approx(0.0025)


def test_the_delay_is_bounded_and_never_negative() -> None:
    d = ActuationDelay(unseen_s=0.0005, max_s=0.02)
    last = stream(d, 1.0, 2.0)
    assert d.delay_s(last, last + 1.0) == 0.02  # a stall: at most max_s
    assert d.delay_s(last, last - 0.01) == 0.0005  # a clock read before the sample's


def test_an_implausible_rate_is_not_believed_and_a_restart_forgets_it() -> None:
    d = ActuationDelay(unseen_s=0.0, max_s=1.0)
    d.add(0.0, 0.0)
    d.add(1000.0, 2.0)  # 500 times the companion's clock: a jump, not a rate
    assert d.rate == 1.0
    stream(d, 2.0, 4.0)
    d.clear()
    assert d.rate == 1.0
    assert d.delay_s(0.0, 0.002) == 0.002
