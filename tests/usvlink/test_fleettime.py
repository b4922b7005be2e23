"""Fleet time: each companion's conversion between its autopilot's telemetry clock and UTC.

Pure logic (``usvlink.companion.fleettime``), and the bus codec's version that carries UTC.
"""

from __future__ import annotations

import struct

import pytest

from usvlink.bus.codec import PayloadError, VesselState, decode_state, encode_state
from usvlink.companion.fleettime import OFFSET_WINDOW, FleetTime

#: 2027-01-01T00:00:00Z in microseconds, and two autopilots' boot instants 73.2 s apart
UTC_US = 1_798_761_600 * 1_000_000
LEADER_BOOT_US = UTC_US - 500_000_000
FOLLOWER_BOOT_US = LEADER_BOOT_US + 73_200_000


def offset_of(boot_us: int) -> FleetTime:
    """A companion that heard one SYSTEM_TIME from an autopilot booted at ``boot_us`` (UTC),
    sent 12.345 s after its boot, on a whole millisecond."""
    clock = FleetTime()
    assert clock.observe(boot_us + 12_345_000, 12_345)
    return clock


def test_a_state_goes_from_one_boot_clock_through_utc_to_another_exactly() -> None:
    """The leader's sample at its telemetry time t reaches a follower whose autopilot booted
    73.2 s later at t - 73.2 s on the follower's clock, to the microsecond: the age the
    follower takes is the real one, not the difference of two boot clocks."""
    leader, follower = offset_of(LEADER_BOOT_US), offset_of(FOLLOWER_BOOT_US)
    t_leader_us = 600_123_456  # 600.123456 s after the leader booted
    utc = leader.to_utc(t_leader_us * 1e-6)
    assert utc is not None and round(utc * 1e6) == LEADER_BOOT_US + t_leader_us
    on_follower = follower.to_own(utc)
    assert on_follower is not None
    assert round(on_follower * 1e6) == t_leader_us - 73_200_000
    # the same clock both ways: the very float the loop makes of ODOMETRY's time_usec
    for us in (0, 1, 20_000, 11_085_000, 123_456_789, 9_999_999_999):
        assert leader.to_own(leader.to_utc(us * 1e-6) or 0.0) == us * 1e-6


def test_the_offset_is_the_smallest_of_the_recent_and_a_new_setting_restarts_it() -> None:
    """ArduPilot reads time_unix_usec before truncating time_boot_ms to the millisecond, so an
    offset lies up to 1 ms above the RTC's shift: the smallest of the last ones is kept. A
    change of more than a second is the RTC set anew."""
    clock = FleetTime()
    shift = LEADER_BOOT_US
    clock.observe(shift + 1_000_000 + 700, 1_000)  # 0.7 ms past the millisecond
    assert clock.offset_us == shift + 700
    clock.observe(shift + 2_000_000 + 40, 2_000)
    clock.observe(shift + 3_000_000 + 999, 3_000)
    assert clock.offset_us == shift + 40
    for k in range(OFFSET_WINDOW):  # the 40 us one leaves the window
        clock.observe(shift + (4 + k) * 1_000_000 + 300, (4 + k) * 1_000)
    assert clock.offset_us == shift + 300
    clock.observe(shift + 5_000_000_000 + 20, 30_000)  # set anew, 4975 s on
    assert clock.offset_us == shift + 4_970_000_000 + 20


def test_no_offset_without_a_set_clock_and_nothing_converts_then() -> None:
    """time_unix_usec 0 is an RTC not yet set (no GPS fix); a UTC before 2015 or after 2100 is
    no clock's. Without an offset nothing converts; a reboot forgets it."""
    clock = FleetTime()
    assert not clock.observe(0, 5_000)
    assert not clock.observe(1_000_000_000_000_000, 5_000)  # 2001
    assert not clock.observe(5_000_000_000_000_000, 5_000)  # 2128
    assert clock.offset_us is None
    assert clock.to_utc(1.0) is None and clock.to_own(UTC_US / 1e6) is None
    clock.observe(UTC_US, 5_000)
    assert clock.to_own(UTC_US / 1e6) == pytest.approx(5.0)
    clock.clear()
    assert clock.offset_us is None and clock.to_utc(1.0) is None


def test_a_version_1_state_is_refused() -> None:
    """Version 1 stamped a state on its sender's telemetry clock; read as UTC it would be
    decades old, so it is refused by its version, not misread."""
    state = VesselState(1, 7, UTC_US / 1e6, 3.0, -4.0, 63.43, 10.39, 0.5, 0.25, 0.0, -0.125)
    data = encode_state(state)
    assert decode_state(data) == state
    old = data[:2] + struct.pack("<B", 1) + data[3:]
    with pytest.raises(PayloadError, match="unsupported version 1"):
        decode_state(old)
