"""The simulated radio: which vessel hears which message, and when.

Pure: ``offer`` takes the sender, the payload, the simulated time and the vessels' true
positions. A sender's states go on air at the radio's broadcast rate (``sitl.comms``); each
other vessel closer than the radio range receives a broadcast unless its link loses it
(Gilbert-Elliott bursts), after the link's latency and jitter, so that broadcasts may arrive out
of order. ``due(t)`` hands out what arrives by then. Every link (sender, receiver) counts what it
delivered, lost and could not reach (``links``); states a sender published between broadcasts
are counted as ``not_broadcast``.
"""

from __future__ import annotations

import heapq
from collections import Counter
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from sitl.comms import BroadcastClock, Channel, LinkModel

#: What became of a broadcast on one link, in the order of ``Radio``'s count planes.
OUTCOMES = ("delivered", "lost", "out_of_range")
_DELIVERED, _LOST, _OUT_OF_RANGE = range(3)


class Delivery(NamedTuple):
    """One broadcast arriving at one receiver; ordered by arrival, then by the order sent (a
    tuple: the queue compares them in C)."""

    at_s: float
    order: int
    sender: int
    receiver: int
    key: str
    payload: bytes


class Radio:
    def __init__(self, range_m: float, model: LinkModel) -> None:
        self.range_m = range_m
        self.model = model
        self._channels: dict[tuple[int, int], Channel] = {}
        self._clocks: dict[int, BroadcastClock] = {}
        self._queue: list[Delivery] = []
        self._order = 0
        self.offered = 0
        self.delivered = 0
        self.out_of_range = 0
        self.lost = 0
        self.not_broadcast = 0
        #: (outcome, sender, receiver) -> count, outcomes as in OUTCOMES; grown to the fleet
        self._counts = np.zeros((len(OUTCOMES), 0, 0), dtype=np.int64)
        #: sender -> messages offered
        self.offered_by: Counter[int] = Counter()

    @property
    def links(self) -> Counter[tuple[int, int, str]]:
        """(sender, receiver, outcome) -> count, for every count above zero; outcome
        delivered, lost or out_of_range."""
        counts = self._counts
        return Counter(
            {(s, r, OUTCOMES[o]): int(counts[o, s, r]) for o, s, r in np.argwhere(counts).tolist()}
        )

    def _grow(self, n: int) -> None:
        old = self._counts.shape[1]
        if n > old:
            grown = np.zeros((len(OUTCOMES), n, n), dtype=np.int64)
            grown[:, :old, :old] = self._counts
            self._counts = grown

    def _channel(self, sender: int, receiver: int) -> Channel:
        ch = self._channels.get((sender, receiver))
        if ch is None:
            ch = self._channels[sender, receiver] = Channel(self.model, sender, receiver)
        return ch

    def offer(
        self,
        sender: int,
        key: str,
        payload: bytes,
        t_s: float,
        positions: npt.NDArray[np.float64],
    ) -> None:
        """``positions`` is (n, 2) north/east of every vessel (rows are radio indices)."""
        self.offered += 1
        self.offered_by[sender] += 1
        clock = self._clocks.get(sender)
        if clock is None:
            clock = self._clocks[sender] = BroadcastClock(self.model.state_rate_hz)
        if not clock.due(t_s):
            self.not_broadcast += 1
            return
        self._grow(positions.shape[0])
        # every receiver's distance at once: each broadcast is judged on n - 1 links
        north, east = positions[:, 0], positions[:, 1]
        beyond = np.hypot(north - north[sender], east - east[sender]) >= self.range_m
        beyond[sender] = False  # no link to itself
        heard = ~beyond
        heard[sender] = False
        far = int(np.count_nonzero(beyond))
        if far:
            self.out_of_range += far
            self._counts[_OUT_OF_RANGE, sender] += beyond
        counts = self._counts
        for rx in np.flatnonzero(heard).tolist():
            at = self._channel(sender, rx).transmit(t_s)
            if at is None:
                self.lost += 1
                counts[_LOST, sender, rx] += 1
                continue
            self._order += 1
            heapq.heappush(self._queue, Delivery(at, self._order, sender, rx, key, payload))

    def due(self, t_s: float) -> list[Delivery]:
        out = []
        while self._queue and self._queue[0].at_s <= t_s + 1e-12:
            out.append(heapq.heappop(self._queue))
        self.delivered += len(out)
        counts = self._counts
        for d in out:
            counts[_DELIVERED, d.sender, d.receiver] += 1
        return out
