"""The pacer: where simulated time should be, given the wall clock and a speed-up.

Real time is speed-up 1; a faster speed-up runs the same schedule sooner. When the loop falls
more than ``max_lag_s`` of simulated time behind, the pacer moves its origin rather than racing
to catch up (counted as a lag event). The wall clock is injected so that the pacer can be tested
without sleeping; a lockstep mode would be another pacer with the same two questions.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable

log = logging.getLogger(__name__)

#: Simulated time the loop may fall behind before it stops catching up.
MAX_LAG_S = 0.25
#: Two simulated times this close are the same instant. Simulated time is steps * dt and a
#: schedule is anchor + n * period: the two differ in their last bits, never by a physics step.
SAME_INSTANT_S = 1e-9


class Ticks:
    """A periodic schedule: the instants anchor + n x period, each computed from n. A running
    sum of periods drifts: 0.005 s added up for 15 s is 1e-12 s off, which once let a 200 Hz
    telemetry sample slip a physics step. (ArduPilot counts its buckets in whole ms.)"""

    __slots__ = ("anchor_s", "n", "period_s")

    def __init__(self, period_s: float, anchor_s: float = 0.0, n: int = 0) -> None:
        self.period_s = period_s
        self.anchor_s = anchor_s
        self.n = n

    @property
    def next_s(self) -> float:
        return self.anchor_s + self.n * self.period_s

    def due(self, t_s: float) -> bool:
        """Whether the next instant is ``t_s`` or past."""
        return t_s + SAME_INSTANT_S >= self.next_s

    def advance(self, periods: int = 1) -> float:
        """The instant ``periods`` on; the new next one."""
        self.n += periods
        return self.next_s

    def restart(self, t_s: float) -> float:
        """One period from ``t_s`` on: the new next instant."""
        self.anchor_s, self.n = t_s, 1
        return self.next_s


def steps_until(t_s: float, event_s: float, dt_s: float) -> int:
    """Whole physics steps of ``dt_s`` from ``t_s`` to the first step at or after ``event_s``
    (0 when it is now or past). The tolerance is in seconds, the same as the schedules' own:
    one in steps let a sample due at 15.355 s slip to 15.356 s once the sum of its intervals
    had drifted 1e-12 s."""
    return max(0, math.ceil((event_s - t_s - SAME_INSTANT_S) / dt_s))


class Pacer:
    """Maps the wall clock to simulated time at ``speedup``."""

    def __init__(
        self,
        speedup: float = 1.0,
        max_lag_s: float = MAX_LAG_S,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if speedup <= 0.0:
            raise ValueError("speedup must be > 0")
        self.speedup = speedup
        self.max_lag_s = max_lag_s
        self._clock = clock
        self._wall0 = clock()
        self.lag_events = 0

    def start(self, t_s: float) -> None:
        """Simulated time ``t_s`` is now."""
        self._wall0 = self._clock() - t_s / self.speedup

    def target_s(self, t_s: float, limit_s: float | None = None) -> float:
        """Where simulated time should be now, from ``t_s`` at most ``max_lag_s`` ahead."""
        target = (self._clock() - self._wall0) * self.speedup
        if limit_s is not None:
            target = min(target, limit_s)
        behind = target - t_s
        if behind > self.max_lag_s:
            self.lag_events += 1
            log.warning("simulation fell %.2f s behind the wall clock", behind)
            self._wall0 += (behind - self.max_lag_s) / self.speedup
            target = t_s + self.max_lag_s
        return target

    def wait_s(self, t_s: float) -> float:
        """Wall seconds until simulated time ``t_s`` is due (0 if it is)."""
        return max(self._wall0 + t_s / self.speedup - self._clock(), 0.0)

    @property
    def elapsed_s(self) -> float:
        """Wall seconds since simulated time 0."""
        return max(self._clock() - self._wall0, 1e-9)
