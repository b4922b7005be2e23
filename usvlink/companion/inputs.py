"""What a companion hears on Zenoh: its leader's state and its own obstacle detections.

Zenoh delivers in its own threads. Every payload is decoded, its UTC stamp brought onto the
receiver's telemetry clock (``usvlink.companion.fleettime``; refused while the receiver has no
offset), and judged on arrival (``usvlink.companion.judge``) against that clock (the
companion's latest telemetry time) and the last value taken; a ``Slot`` keeps what passed
and counts what did not, by reason. A value taken before the receiver's clock was known, or
before it restarted, is dropped when the loop finds it lies far in the future.
``NeighbourInputs`` undeclares its subscriptions on close.
"""

from __future__ import annotations

import threading
from collections import Counter
from collections.abc import Callable
from typing import Generic, Protocol, TypeVar

import zenoh

from usvlink.bus import keys
from usvlink.bus.codec import (
    ObstacleReport,
    PayloadError,
    VesselState,
    decode_obstacles,
    decode_state,
)
from usvlink.bus.subscriptions import Subscriptions
from usvlink.companion.fleettime import FleetTime
from usvlink.companion.judge import Limits, Verdict, judge_report, judge_state
from usvlink.companion.policy import CLOCK_RESTART_S
from usvlink.resources import Closing


class Stamped(Protocol):
    @property
    def stamp_s(self) -> float: ...


T = TypeVar("T", bound=Stamped)
Clock = Callable[[], float | None]

#: The reason a payload that does not decode is counted under.
UNDECODABLE = "undecodable"
#: The reason a payload is counted under while the receiver has no UTC offset.
NO_FLEET_TIME = "no_fleet_time"


class Slot(Generic[T]):
    """The newest value that passed its judge; refusals counted by reason."""

    def __init__(self, judge: Callable[[T, T | None, float | None], Verdict], clock: Clock) -> None:
        self._judge = judge
        self._clock = clock
        self._value: T | None = None
        self._lock = threading.Lock()
        self.received = 0
        self.rejected: Counter[str] = Counter()

    def offer(self, value: T) -> Verdict:
        with self._lock:
            self.received += 1
            verdict = self._judge(value, self._value, self._clock())
            if verdict == Verdict.OK:
                self._value = value
            else:
                self.rejected[verdict] += 1
            return verdict

    def reject(self, reason: str) -> None:
        with self._lock:
            self.received += 1
            self.rejected[reason] += 1

    def get(self, now_s: float) -> T | None:
        """The value, unless it belongs to another epoch of the clock: taken before the
        receiver's clock was known (or before it restarted) and now far in its future."""
        with self._lock:
            value = self._value
            if value is not None and value.stamp_s > now_s + CLOCK_RESTART_S:
                self._value = None
                self.rejected[Verdict.FUTURE] += 1
                return None
            return value

    def peek(self) -> T | None:
        with self._lock:
            return self._value

    def clear(self) -> None:
        """Forget the value (its stamps belong to a clock that restarted)."""
        with self._lock:
            self._value = None


class NeighbourInputs(Closing):
    """A follower's subscriptions: its leader's state and its own obstacle detections."""

    def __init__(
        self,
        session: zenoh.Session,
        prefix: str,
        vessel_id: int,
        leader_id: int,
        limits: Limits,
        clock: Clock,
        fleet_time: FleetTime,
        in_order: bool = False,
    ) -> None:
        """``fleet_time``: the companion's UTC offset, with which the stamps are brought onto
        its clock; ``in_order``: take samples in Zenoh's receiving thread, in the order sent
        (lockstep: before the simulator's clock that follows them)."""
        self.limits = limits
        self.fleet_time = fleet_time
        self.leader: Slot[VesselState] = Slot(
            lambda s, last, now: judge_state(limits, s, leader_id, last, now), clock
        )
        self.obstacles: Slot[ObstacleReport] = Slot(
            lambda r, last, now: judge_report(limits, r, vessel_id, last, now), clock
        )
        self._subs = Subscriptions(session, in_order=in_order)
        self._subs.subscribe(keys.heard(prefix, keys.state(leader_id)), self._on_leader)
        self._subs.subscribe(keys.heard(prefix, keys.obstacles(vessel_id)), self._on_obstacles)

    def _on_leader(self, sample: zenoh.Sample) -> None:
        try:
            state = decode_state(sample.payload.to_bytes())
        except PayloadError:
            self.leader.reject(UNDECODABLE)
            return
        own = self.fleet_time.to_own(state.stamp_s)
        if own is None:
            self.leader.reject(NO_FLEET_TIME)
            return
        self.leader.offer(state._replace(stamp_s=own))

    def _on_obstacles(self, sample: zenoh.Sample) -> None:
        try:
            report = decode_obstacles(sample.payload.to_bytes())
        except PayloadError:
            self.obstacles.reject(UNDECODABLE)
            return
        own = self.fleet_time.to_own(report.stamp_s)
        if own is None:
            self.obstacles.reject(NO_FLEET_TIME)
            return
        self.obstacles.offer(report._replace(stamp_s=own))

    @property
    def undecodable(self) -> int:
        """Payloads that did not decode at all."""
        return self.leader.rejected[UNDECODABLE] + self.obstacles.rejected[UNDECODABLE]

    def rejected(self) -> dict[str, int]:
        """Refusals of both slots by reason."""
        return dict(self.leader.rejected + self.obstacles.rejected)

    def clear(self) -> None:
        self.leader.clear()
        self.obstacles.clear()

    def close(self) -> None:
        self._subs.close()
