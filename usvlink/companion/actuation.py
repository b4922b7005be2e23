"""How long after its stamp a sample's command acts, on the autopilot's clock, pure.

A companion takes a sample stamped t (ODOMETRY's ``time_usec``, the autopilot's clock) and
sends its command some time later; the autopilot applies it when it next reads its input. The
funnel laws at their final widths correct most of an error per sample, so that delay matters:
the paper's Case 2 at 200 Hz falls into a limit cycle from about 3 ms (docs/controller.md,
"Actuation delay"). ``ActuationDelay`` estimates it for every sample from what the companion sees:

- its own time from taking the sample to sending the command (its monotonic clock), at
  ``rate`` times that on the autopilot's clock: 1 on a real vessel (the clocks agree to
  1e-4), the speed-up of a paced simulator. The rate is measured over the samples since the
  start (or the last ``clear``), once they span ``RATE_BASELINE_S``;
- plus what it cannot see, ``unseen_s`` from the scenario: the sample's way to the companion,
  the command's way to the autopilot and the wait for the autopilot to take it (on a Rover,
  up to 20 ms: ``Rover::read_radio`` reads the RC overrides MANUAL_CONTROL sets at 50 Hz).

What a companion cannot see varies too: in a paced simulator on two shared cores, the delay
measured by the simulator correlates with this estimate at 0.2-0.4 only (docs/controller.md).

Plain values in, plain values out: the caller reads the clocks.
"""

from __future__ import annotations

#: the samples must span this much of the companion's clock before their rate is believed
RATE_BASELINE_S = 1.0
#: the autopilot's clock against the companion's is believed inside these bounds only
RATE_BOUNDS = (0.1, 20.0)


class ActuationDelay:
    """The delay from a sample's stamp to its command acting, on the autopilot's clock."""

    def __init__(self, unseen_s: float, max_s: float) -> None:
        self.unseen_s = unseen_s
        self.max_s = max_s
        self._first: tuple[float, float] | None = None
        self.rate = 1.0

    def clear(self) -> None:
        """Forget every sample (the autopilot's clock restarted)."""
        self._first = None
        self.rate = 1.0

    def add(self, stamp_s: float, taken_s: float) -> None:
        """A sample stamped ``stamp_s`` (the autopilot's clock) taken at ``taken_s`` (the
        companion's): the clocks' rate from the first sample since the start or ``clear``."""
        if self._first is None:
            self._first = (stamp_s, taken_s)
            return
        span = taken_s - self._first[1]
        if span >= RATE_BASELINE_S:
            rate = (stamp_s - self._first[0]) / span
            if RATE_BOUNDS[0] <= rate <= RATE_BOUNDS[1]:
                self.rate = rate

    def delay_s(self, taken_s: float, sending_s: float) -> float:
        """The delay of the command for a sample taken at ``taken_s`` and sent at
        ``sending_s`` (both the companion's clock), in [0, ``max_s``]."""
        seen = self.rate * (sending_s - taken_s)
        return min(max(seen, 0.0) + self.unseen_s, self.max_s)
