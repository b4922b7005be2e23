"""The companion's feed of setpoints, as Rover's radio failsafe judges it (pure)."""

from __future__ import annotations

from usvlink.companion.rcfeed import (
    ENGAGE_AFTER_S,
    FEED_GAP_S,
    NEUTRAL_PERIOD_S,
    SetpointFeed,
    feed_gap_s,
)


def test_the_feed_must_run_a_while_before_the_autopilot_may_leave_hold() -> None:
    feed = SetpointFeed()
    assert not feed.ready(0.0) and feed.neutral_due(0.0)
    t = 0.0
    while t < ENGAGE_AFTER_S - 1e-9:
        feed.sent(t)
        assert not feed.ready(t)
        t = round(t + 0.02, 9)  # 50 Hz
    feed.sent(t)
    assert feed.ready(t) and feed.fed_s(t) == ENGAGE_AFTER_S


def test_neutral_setpoints_come_at_most_every_period() -> None:
    feed = SetpointFeed()
    feed.sent(1.0)
    assert not feed.neutral_due(1.0 + NEUTRAL_PERIOD_S / 2)
    assert feed.neutral_due(1.0 + NEUTRAL_PERIOD_S)
    assert feed.neutral_due(0.5)  # a clock that went back (a reboot)


def test_a_gap_breaks_the_feed_and_a_reboot_forgets_it() -> None:
    feed = SetpointFeed()
    for k in range(20):
        feed.sent(k * 0.02)
    assert feed.ready(0.4)
    assert feed.fed_s(0.38 + FEED_GAP_S) == 0.0  # silent for the gap: not fed
    feed.sent(0.38 + FEED_GAP_S)  # starts again
    assert not feed.ready(0.38 + FEED_GAP_S)
    feed.clear()
    assert feed.since_s is None and feed.fed_s(1.0) == 0.0 and feed.neutral_due(1.0)


def test_a_slow_feed_is_still_one_feed() -> None:
    """Below 4 Hz two sample periods break the feed, not Rover's shortest timeout: a companion
    at 1 Hz still engages (and is warned of the radio failsafe, test_sampling.py)."""
    assert feed_gap_s(50.0) == FEED_GAP_S and feed_gap_s(1.0) == 2.0
    feed = SetpointFeed(feed_gap_s(1.0))
    feed.sent(0.0)
    feed.sent(1.0)
    assert feed.ready(1.0) and feed.fed_s(1.5) == 1.0
