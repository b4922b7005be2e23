"""Whether the autopilot reads this companion's setpoints: its RC channels, read back (pure).

A Rover boat with no RC receiver takes a companion's MANUAL_CONTROL as RC overrides: each axis
lands on its channel's PWM range (``GCS_MAVLINK::manual_override``,
``usvlink.mavlink.ardupilot.axis_to_pwm``), and ``Rover::read_radio`` reads them at 50 Hz.
RC_CHANNELS reports what each channel read last (``GCS_MAVLINK::send_rc_channels``:
``RC_Channels::get_radio_in``), stamped on the autopilot's clock. So while the autopilot takes
this companion's setpoints, its throttle (RC3) and steering (RC1) PWMs are those of one of the
setpoints sent shortly before. When they are something else, someone else's setpoints are read:
a ground station's or a joystick's, a receiver's, or channels whose ranges
(``RC1_MIN``..``RC3_MAX``) are not the ones the companion read. A channel that has read nothing
reports 0: the autopilot drops this companion's setpoints (its system id is no ground
station's to it, ``MAV_GCS_SYSID``).

``ReadBack`` keeps the PWM pairs of the setpoints sent in the last ``KEPT_S`` (and always the
last one, which the channels keep until a new one is read) and sorts each report: ``MATCHED``
when its pair is among them, ``FOREIGN`` when not, and ``STALE`` for the foreign report with
which the reports have not matched for ``STALE_S``: the companion warns of that one while it
drives.

Plain values in, plain values out: times on the autopilot's clock (ODOMETRY's ``time_usec``
for a setpoint's sample, RC_CHANNELS' ``time_boot_ms``), PWMs in microseconds.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from enum import Enum

#: a setpoint counts as possibly read back this long after its sample (s): Rover reads within
#: 20 ms, and a report at the companion's request rate (``READBACK_RATE_HZ``) follows within
#: 100 ms; the rest is margin for a late stream
KEPT_S = 0.5
#: reports that have not matched for this long (s), while the companion drives, are warned of
STALE_S = 1.0
#: RC_CHANNELS is asked for at this rate (Hz): 54 bytes a report
READBACK_RATE_HZ = 10.0
#: the most setpoints kept
SENT_KEPT = 500


class Report(Enum):
    """What one report of the channels says of this companion's setpoints."""

    MATCHED = "matched"
    FOREIGN = "foreign"
    STALE = "stale"  # foreign, and none has matched for STALE_S since


@dataclass
class ReadBack:
    """The setpoints' PWM pairs sent lately, and how the autopilot's reports of its channels
    compared with them."""

    kept_s: float = KEPT_S
    stale_s: float = STALE_S
    #: (sample time s, (throttle PWM, steering PWM)), oldest first; at most ``SENT_KEPT``
    #: (half a second at 1 kHz), whatever the stamps do
    sent_pairs: deque[tuple[float, tuple[int, int]]] = field(
        default_factory=lambda: deque(maxlen=SENT_KEPT)
    )
    matched: int = 0
    foreign: int = 0
    #: the last report that matched (its time, s), and the last that did not (its pair)
    last_match_s: float | None = None
    last_foreign: tuple[int, int] | None = None
    #: the first report since the last match, or since the start when none has matched
    _unmatched_since_s: float | None = None
    _stale_said: bool = False  # this run of foreign reports has been STALE

    def sent(self, t_s: float, pair: tuple[int, int]) -> None:
        """A setpoint for the sample at ``t_s`` went, landing on the channels as ``pair``."""
        pairs = self.sent_pairs
        pairs.append((t_s, pair))
        while len(pairs) > 1 and pairs[0][0] < t_s - self.kept_s:
            pairs.popleft()

    def seen(self, t_s: float, pair: tuple[int, int]) -> Report:
        """A report at ``t_s`` of the channels reading ``pair``."""
        if any(p == pair for _, p in self.sent_pairs):
            self.matched += 1
            self.last_match_s = t_s
            self._unmatched_since_s = None
            self._stale_said = False
            return Report.MATCHED
        self.foreign += 1
        self.last_foreign = pair
        if self._unmatched_since_s is None:
            self._unmatched_since_s = t_s
        if not self._stale_said and self.unmatched_s(t_s) >= self.stale_s:
            self._stale_said = True
            return Report.STALE
        return Report.FOREIGN

    def unmatched_s(self, t_s: float) -> float:
        """How long the reports up to ``t_s`` have not matched (0 when the last did)."""
        since = self._unmatched_since_s
        return 0.0 if since is None else max(0.0, t_s - since)

    def clear(self) -> None:
        """Forget the setpoints sent and the run of reports (the autopilot rebooted); the
        counts stay."""
        self.sent_pairs.clear()
        self._unmatched_since_s = None
        self._stale_said = False
