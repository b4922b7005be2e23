"""The fleet's shared time: UTC, from each autopilot's GPS clock, for the stamps on the bus.

Each companion judges its inputs on its own autopilot's telemetry clock (ODOMETRY's
``time_usec``, microseconds since that autopilot booted). Two autopilots boot at different
times, so a stamp on one's clock means nothing on another's. On the bus every stamp is
therefore UTC, in seconds since the Unix epoch, and each companion converts between UTC and its
own telemetry clock with its autopilot's offset.

ArduPilot gives that offset in SYSTEM_TIME (``GCS_MAVLINK::send_system_time``): ``time_unix_usec``
from its real-time clock, which GPS sets once it has a fix (``AP_RTC``; 0 until then), and
``time_boot_ms``. The RTC is the boot clock shifted by an offset GPS sets (older releases once,
``AP_RTC::rtc_shift``; current ones trim it slowly, ``AP_RTC::slew_towards``), but the two
fields are read a moment apart and ``time_boot_ms`` is truncated to the millisecond, so each
message's ``time_unix_usec - 1000 time_boot_ms`` lies up to 1 ms above the offset. The smallest
of the last ``OFFSET_WINDOW`` is taken. A change of more than ``OFFSET_RESET_S`` (the
RTC set anew, say from a better source) starts the window again.

Conversions are in whole microseconds, so a stamp goes from one vessel's clock through UTC to
another's and back without rounding: two vessels whose offsets agree see each other's stamps
exactly as they were taken. Where the firmware sets the RTC from GPS once, two autopilots'
crystals drift apart by tens of parts per million: about 10 ms over a 200 s run at 50 ppm
(docs/deployment.md, "Fleet time").
"""

from __future__ import annotations

from collections import deque

#: SYSTEM_TIME offsets kept; the smallest is the one used.
OFFSET_WINDOW = 16
#: An offset this far from the one in use is a clock set anew: the window starts again.
OFFSET_RESET_S = 1.0
#: UTC outside these (2015-01-01 and 2100-01-01, in microseconds) is not a clock's.
UTC_MIN_US = 1_420_070_400 * 1_000_000
UTC_MAX_US = 4_102_444_800 * 1_000_000


def to_utc_s(t_s: float, offset_us: int) -> float:
    """A time on a telemetry clock as UTC seconds, with that clock's offset (us)."""
    # divided, not multiplied by 1e-6: one rounding, so that on_clock_s finds the microsecond
    return (round(t_s * 1e6) + offset_us) / 1e6


def on_clock_s(utc_s: float, offset_us: int) -> float:
    """A UTC stamp on a telemetry clock with that offset (us)."""
    # as the loop turns ODOMETRY's time_usec into seconds: the same float for the same us
    return (round(utc_s * 1e6) - offset_us) * 1e-6


class FleetTime:
    """One companion's conversion between its autopilot's telemetry clock and UTC."""

    def __init__(self) -> None:
        self._offsets: deque[int] = deque(maxlen=OFFSET_WINDOW)
        #: UTC minus the telemetry clock, in microseconds; None until a SYSTEM_TIME with the
        #: RTC set arrived (one attribute, read by Zenoh's threads as the loop writes it)
        self.offset_us: int | None = None

    def observe(self, time_unix_usec: int, time_boot_ms: int) -> bool:
        """One SYSTEM_TIME; False when it gives no offset (the RTC not yet set, or a UTC no
        clock of this century has)."""
        if not (UTC_MIN_US <= time_unix_usec <= UTC_MAX_US) or time_boot_ms < 0:
            return False
        offset = time_unix_usec - 1000 * time_boot_ms
        current = self.offset_us
        if current is not None and abs(offset - current) > OFFSET_RESET_S * 1e6:
            self._offsets.clear()
        self._offsets.append(offset)
        self.offset_us = min(self._offsets)
        return True

    def clear(self) -> None:
        """Forget the offset (the telemetry clock restarted: a reboot)."""
        self._offsets.clear()
        self.offset_us = None

    def to_utc(self, t_s: float) -> float | None:
        """A time on the telemetry clock as UTC seconds; None without an offset."""
        offset = self.offset_us
        return None if offset is None else to_utc_s(t_s, offset)

    def to_own(self, utc_s: float) -> float | None:
        """A UTC stamp on this telemetry clock; None without an offset."""
        offset = self.offset_us
        return None if offset is None else on_clock_s(utc_s, offset)
