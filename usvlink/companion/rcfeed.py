"""The companion's stream of setpoints, as Rover's radio failsafe judges it.

A Rover boat with no RC receiver fitted takes a companion's MANUAL_CONTROL as its RC input.
With ``FS_THR_ENABLE`` on, ``Rover::radio_failsafe_check`` finds the radio lost whenever no new
override has been read for ``RC_FS_TIMEOUT`` (0.5-10 s, default 1 s): MANUAL then takes no
throttle and no steering (``Mode::get_pilot_input``), and ``FS_TIMEOUT`` later the boat goes to
``FS_ACTION``, outside HOLD. From boot there has been no RC input at all, so the condition holds
until the first override is read, and a boat switched out of HOLD before that fails safe at
once (``Rover::failsafe_trigger``: the condition started at boot).

So every companion feeds its boat setpoints at every sample: the formation's when it commands,
neutral ones (no thrust, no yaw moment) otherwise, also on the leader, which sails its own
route in AUTO. It asks for the driving mode only once its feed has run ``ENGAGE_AFTER_S``,
five of Rover's 50 Hz reads. When the companion dies the feed stops, and the boat's thrust stops
``RC_FS_TIMEOUT`` later instead of driving on with the last setpoint (docs/real-rover.md).

``SetpointFeed`` is pure: it is told when setpoints were sent, on the telemetry clock.
"""

from __future__ import annotations

from dataclasses import dataclass

#: Neutral setpoints are sent at most this often (s): ten within Rover's shortest
#: ``RC_FS_TIMEOUT``, 0.5 s.
NEUTRAL_PERIOD_S = 0.05
#: The feed has run this long (s) before the companion asks for the driving mode.
ENGAGE_AFTER_S = 0.1
#: A gap this long (s) between setpoints breaks the feed: Rover's shortest ``RC_FS_TIMEOUT``
#: (or two sample periods, where samples come slower than 4 Hz: a feed that slow is warned of,
#: ``usvlink.control.sampling.radio_failsafe_warning``, and still counted as one).
FEED_GAP_S = 0.5


def feed_gap_s(sample_rate_hz: float) -> float:
    """The gap that breaks a feed of setpoints sent once per sample at ``sample_rate_hz``."""
    return max(FEED_GAP_S, 2.0 / sample_rate_hz)


@dataclass
class SetpointFeed:
    """When the unbroken run of setpoints to the autopilot began, and when the last went."""

    gap_s: float = FEED_GAP_S
    since_s: float | None = None
    last_s: float | None = None

    def _unbroken(self, t_s: float) -> bool:
        """Whether the last setpoint went less than ``gap_s`` before ``t_s``."""
        return self.last_s is not None and 0.0 <= t_s - self.last_s < self.gap_s

    def sent(self, t_s: float) -> None:
        """A setpoint went at telemetry time ``t_s``."""
        if not self._unbroken(t_s):
            self.since_s = t_s
        self.last_s = t_s

    def neutral_due(self, t_s: float) -> bool:
        """Whether a neutral setpoint is due at ``t_s`` (none for ``NEUTRAL_PERIOD_S``)."""
        return self.last_s is None or not 0.0 <= t_s - self.last_s < NEUTRAL_PERIOD_S

    def fed_s(self, t_s: float) -> float:
        """How long the feed has run unbroken at ``t_s``; 0 when it is not running."""
        if self.since_s is None or self.last_s is None or not self._unbroken(t_s):
            return 0.0
        return self.last_s - self.since_s

    def ready(self, t_s: float) -> bool:
        """Whether the autopilot has been fed long enough at ``t_s`` to leave HOLD."""
        return self.fed_s(t_s) >= ENGAGE_AFTER_S - 1e-9

    def clear(self) -> None:
        """Forget the feed (the autopilot rebooted: its RC input starts again)."""
        self.since_s = self.last_s = None
