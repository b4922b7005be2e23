"""The inter-vessel radio's timing and loss, one model for networked and offline runs, pure.

A sender broadcasts its state at ``state_rate_hz`` (apart from its control rate: of the states
its companion publishes, one per broadcast period goes on air). Every (sender, receiver) link
loses a broadcast independently with ``loss_probability`` (Bernoulli), or, given
``mean_burst``, by a Gilbert-Elliott chain: in its good state nothing is lost, in its bad state
everything; it enters the bad state with probability ``p`` per broadcast and leaves with
``q = 1 / mean_burst``, so that the long-run loss is ``loss_probability = p / (p + q)`` and bursts
are geometric with mean ``mean_burst``. A broadcast that
is not lost arrives ``latency_s`` plus Gaussian jitter (``jitter_s``, standard deviation;
never before it was sent) later, so that broadcasts can arrive out of order. Every link draws
from its own generator, seeded by (seed, sender, receiver): the same scenario and seed give the
same deliveries in both engines.

``Channel`` is one link, broadcast by broadcast (the networked radio); ``newest_delivered``
turns a link into, for each of the receiver's samples, the newest broadcast it holds by then
(the offline engine).
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from sitl.clock import SAME_INSTANT_S, Ticks


@dataclass(frozen=True)
class LinkModel:
    """The radio's parameters (``[sim.radio]``), the same on every link."""

    latency_s: float = 0.0
    jitter_s: float = 0.0
    loss_probability: float = 0.0
    mean_burst: float | None = None  # None: independent (Bernoulli) losses
    state_rate_hz: float | None = None  # None: every state the companion publishes
    seed: int = 1

    def enter_bad(self) -> float:
        """Per-broadcast probability of a good link going bad."""
        loss = self.loss_probability
        if loss <= 0.0:
            return 0.0
        if loss >= 1.0 or self.mean_burst is None:
            return 1.0
        return min(1.0, loss / (1.0 - loss) / self.mean_burst)


class Channel:
    """One (sender, receiver) link: whether each broadcast arrives, and when."""

    def __init__(self, model: LinkModel, sender: int, receiver: int) -> None:
        self.model = model
        self._rng = random.Random(f"{model.seed}:{sender}->{receiver}")
        self._bernoulli = model.mean_burst is None
        self._p = model.enter_bad()
        self._q = 1.0 / model.mean_burst if model.mean_burst is not None else 1.0
        self._bad = False
        if model.loss_probability >= 1.0:
            self._bad, self._q = True, 0.0

    def transmit(self, t_s: float) -> float | None:
        """The arrival time of a broadcast sent at ``t_s``; None when it is lost."""
        rng = self._rng
        if self._bernoulli:
            loss = self.model.loss_probability
            self._bad = loss > 0.0 and rng.random() < loss
        elif self._bad:
            if rng.random() < self._q:
                self._bad = False
        elif self._p > 0.0 and rng.random() < self._p:
            self._bad = True
        jitter = rng.gauss(0.0, self.model.jitter_s) if self.model.jitter_s > 0.0 else 0.0
        if self._bad:
            return None
        return t_s + max(0.0, self.model.latency_s + jitter)


class BroadcastClock:
    """Which of a sender's states go on air at ``state_rate_hz``."""

    def __init__(self, rate_hz: float | None) -> None:
        self.period_s = 0.0 if rate_hz is None else 1.0 / rate_hz
        self._ticks: Ticks | None = None  # from the first broadcast

    def due(self, t_s: float) -> bool:
        if self.period_s == 0.0:  # every sample
            return True
        ticks = self._ticks
        if ticks is None:  # the first broadcast anchors the grid
            self._ticks = Ticks(self.period_s, t_s, 1)
            return True
        if not ticks.due(t_s):
            return False
        # on the grid of the first broadcast, skipping periods that passed unheard
        missed = max(0, math.floor((t_s + SAME_INSTANT_S - ticks.next_s) / self.period_s))
        ticks.advance(missed + 1)
        return True


def newest_delivered(
    model: LinkModel,
    sender: int,
    receiver: int,
    sample_times_s: npt.NDArray[np.float64],
    pipeline_s: float = 0.0,
) -> npt.NDArray[np.int64]:
    """For each receiver sample k (time ``sample_times_s[k]``), the index of the newest sender
    sample it has heard (-1: none yet), the sender sampling on the same times. ``pipeline_s``
    is added to every delay (the sender's companion and the relay between telemetry and air)."""
    clock = BroadcastClock(model.state_rate_hz)
    channel = Channel(model, sender, receiver)
    sent: list[int] = []
    arrive: list[float] = []
    for b, t in enumerate(sample_times_s):
        if not clock.due(float(t)):
            continue
        at = channel.transmit(float(t))
        if at is not None:
            sent.append(b)
            arrive.append(at + pipeline_s)
    out = np.full(len(sample_times_s), -1, dtype=np.int64)
    if not sent:
        return out
    order = np.argsort(np.array(arrive), kind="stable")
    arrive_sorted = np.array(arrive)[order]
    newest = np.maximum.accumulate(np.array(sent, dtype=np.int64)[order])
    heard = np.searchsorted(arrive_sorted, sample_times_s + 1e-9, side="right")
    has = heard > 0
    out[has] = newest[heard[has] - 1]
    return out
