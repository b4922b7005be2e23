"""The autopilot's RC channels read back against the setpoints sent (pure)."""

from __future__ import annotations

from usvlink.companion.readback import KEPT_S, SENT_KEPT, STALE_S, ReadBack, Report
from usvlink.mavlink.ardupilot import axis_to_pwm
from usvlink.mavlink.codec import INT16_MAX

A, B, C = (1500, 1500), (1740, 1700), (1100, 1900)


def test_a_setpoint_lands_on_its_channels_pwm_as_rover_maps_it() -> None:
    """``GCS_MAVLINK::manual_override`` onto 1100-1900 us: the ends, the centre, truncation
    towards the lower microsecond, and INT16_MAX releasing the channel."""
    assert axis_to_pwm(-1000, 1100, 1900) == 1100
    assert axis_to_pwm(0, 1100, 1900) == 1500
    assert axis_to_pwm(1000, 1100, 1900) == 1900
    assert axis_to_pwm(601, 1100, 1900) == 1740  # 1740.4
    assert axis_to_pwm(-601, 1100, 1900) == 1259  # 1259.6, truncated
    assert axis_to_pwm(INT16_MAX, 1100, 1900) == 0


def test_reports_of_recent_setpoints_match_and_others_are_foreign() -> None:
    rb = ReadBack()
    rb.sent(1.00, A)
    rb.sent(1.02, B)
    assert rb.seen(1.03, B) == Report.MATCHED
    assert rb.seen(1.04, A) == Report.MATCHED  # read before B was: still one of ours
    assert rb.seen(1.05, C) == Report.FOREIGN
    assert (rb.matched, rb.foreign, rb.last_foreign) == (2, 1, C)
    assert rb.last_match_s == 1.04


def test_old_setpoints_are_dropped_but_the_last_is_kept() -> None:
    """A setpoint older than ``KEPT_S`` is no longer one the channels can show, except the last
    sent, which they keep until a new one is read."""
    rb = ReadBack()
    rb.sent(0.0, A)
    rb.sent(0.1, B)
    rb.sent(0.1 + KEPT_S + 0.01, B)
    assert rb.seen(0.7, A) == Report.FOREIGN
    assert rb.seen(0.7, B) == Report.MATCHED
    rb.sent(5.0, C)  # long after: the only one kept is the newest
    assert [p for _, p in rb.sent_pairs] == [C]
    assert rb.seen(5.1, C) == Report.MATCHED
    for _ in range(2 * SENT_KEPT):  # stamps that do not move keep no more than SENT_KEPT
        rb.sent(6.0, A)
    assert len(rb.sent_pairs) == SENT_KEPT


def test_a_run_of_foreign_reports_turns_stale_once() -> None:
    """``STALE`` once per run of foreign reports, on the first at least ``STALE_S`` after the
    run began; a match ends the run."""
    assert STALE_S == 1.0  # the times below are exact in binary
    rb = ReadBack()
    rb.sent(0.0, A)
    assert rb.seen(0.25, C) == Report.FOREIGN
    assert rb.unmatched_s(0.75) == 0.5
    assert rb.seen(1.125, C) == Report.FOREIGN
    assert rb.seen(1.25, C) == Report.STALE
    assert rb.seen(1.5, C) == Report.FOREIGN  # said once
    rb.sent(2.0, A)
    assert rb.seen(2.0625, A) == Report.MATCHED and rb.unmatched_s(2.0625) == 0.0
    assert rb.seen(2.125, C) == Report.FOREIGN
    assert rb.seen(3.125, C) == Report.STALE  # a new run


def test_clear_forgets_the_setpoints_and_the_run_but_keeps_the_counts() -> None:
    rb = ReadBack()
    rb.sent(0.0, A)
    rb.seen(0.1, C)
    rb.clear()
    assert not rb.sent_pairs and rb.unmatched_s(10.0) == 0.0
    assert rb.foreign == 1
    assert rb.seen(0.2, A) == Report.FOREIGN  # nothing sent since the reboot
