"""The simulated radio: which vessel hears which message, and when.

Pure: ``offer`` takes the sender, the payload, the simulated time and the vessels' true
positions; a copy is scheduled for every other vessel closer than the radio range and not lost
(seeded Bernoulli loss), ``latency_s`` later. ``due(t)`` hands out what arrives by then.
Every link (sender, receiver) counts what it delivered, lost and could not reach (``links``).
"""

from __future__ import annotations

import heapq
import math
import random
from collections import Counter
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt


@dataclass(order=True)
class Delivery:
    at_s: float
    order: int
    sender: int = field(compare=False)
    receiver: int = field(compare=False)
    key: str = field(compare=False)
    payload: bytes = field(compare=False)


class Radio:
    def __init__(
        self, range_m: float, loss_probability: float, latency_s: float, seed: int
    ) -> None:
        self.range_m = range_m
        self.loss_probability = loss_probability
        self.latency_s = latency_s
        self._rng = random.Random(seed)
        self._queue: list[Delivery] = []
        self._order = 0
        self.offered = 0
        self.delivered = 0
        self.out_of_range = 0
        self.lost = 0
        #: (sender, receiver, outcome) -> count; outcome delivered, lost or out_of_range
        self.links: Counter[tuple[int, int, str]] = Counter()
        #: sender -> messages offered
        self.offered_by: Counter[int] = Counter()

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
        sx, sy = positions[sender]
        for rx in range(positions.shape[0]):
            if rx == sender:
                continue
            if math.hypot(positions[rx, 0] - sx, positions[rx, 1] - sy) >= self.range_m:
                self.out_of_range += 1
                self.links[sender, rx, "out_of_range"] += 1
                continue
            if self.loss_probability > 0.0 and self._rng.random() < self.loss_probability:
                self.lost += 1
                self.links[sender, rx, "lost"] += 1
                continue
            self._order += 1
            heapq.heappush(
                self._queue, Delivery(t_s + self.latency_s, self._order, sender, rx, key, payload)
            )

    def due(self, t_s: float) -> list[Delivery]:
        out = []
        while self._queue and self._queue[0].at_s <= t_s + 1e-12:
            out.append(heapq.heappop(self._queue))
        self.delivered += len(out)
        for d in out:
            self.links[d.sender, d.receiver, "delivered"] += 1
        return out
