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
import math
from collections import Counter
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from sitl.comms import BroadcastClock, Channel, LinkModel


@dataclass(order=True)
class Delivery:
    at_s: float
    order: int
    sender: int = field(compare=False)
    receiver: int = field(compare=False)
    key: str = field(compare=False)
    payload: bytes = field(compare=False)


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
        #: (sender, receiver, outcome) -> count; outcome delivered, lost or out_of_range
        self.links: Counter[tuple[int, int, str]] = Counter()
        #: sender -> messages offered
        self.offered_by: Counter[int] = Counter()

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
        sx, sy = positions[sender]
        for rx in range(positions.shape[0]):
            if rx == sender:
                continue
            if math.hypot(positions[rx, 0] - sx, positions[rx, 1] - sy) >= self.range_m:
                self.out_of_range += 1
                self.links[sender, rx, "out_of_range"] += 1
                continue
            at = self._channel(sender, rx).transmit(t_s)
            if at is None:
                self.lost += 1
                self.links[sender, rx, "lost"] += 1
                continue
            self._order += 1
            heapq.heappush(self._queue, Delivery(at, self._order, sender, rx, key, payload))

    def due(self, t_s: float) -> list[Delivery]:
        out = []
        while self._queue and self._queue[0].at_s <= t_s + 1e-12:
            out.append(heapq.heappop(self._queue))
        self.delivered += len(out)
        for d in out:
            self.links[d.sender, d.receiver, "delivered"] += 1
        return out
