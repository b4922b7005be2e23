"""Small numeric helpers shared by the controller and the simulator."""

from __future__ import annotations

import math

import numpy as np

from usvlink._jit import jitable


@jitable
def clip_symmetric(value: float, limit: float) -> float:
    """Clip to [-limit, limit]."""
    if value > limit:
        return limit
    if value < -limit:
        return -limit
    return value


#: Below a whole millisecond by less than this, an age is on it (1 ns, far below 1 us stamps).
AGE_SLACK_MS = 1e-6


class AgeHistogram:
    """Ages in 1 ms bins over a whole run (p50 and p99 to the bin, the maximum exact).

    The quantiles add up the bins only as far as the highest one filled (``top``): a companion
    asks for them with every diagnostics message, of ages that fill the first few hundred of
    the ten thousand bins."""

    BINS = 10_000  # 10 s; older ones share the last bin

    def __init__(self) -> None:
        self.counts = np.zeros(self.BINS, dtype=np.int64)
        self.n = 0
        self.max_s = -math.inf
        self.top = -1  # the highest bin filled

    def add(self, age_s: float) -> None:
        # ages are differences of whole-microsecond stamps in floating point: 5 ms comes out
        # as 4.99999999999545 ms, which belongs in the 5 ms bin, not the 4 ms one
        k = min(self.BINS - 1, max(0, math.floor(age_s * 1e3 + AGE_SLACK_MS)))
        self.counts[k] += 1
        self.n += 1
        self.max_s = max(self.max_s, age_s)
        if k > self.top:
            self.top = k

    def quantiles_ms(self, *qs: float) -> list[float]:
        """The bin (ms) in which each q-quantile lies."""
        cumulative = np.cumsum(self.counts[: self.top + 1])
        return [float(k) for k in np.searchsorted(cumulative, [q * self.n for q in qs])]

    def count_by_ms(self) -> dict[str, int]:
        """The count in each non-empty 1 ms bin, by the bin's lower edge in ms."""
        return {str(int(k)): int(self.counts[k]) for k in np.flatnonzero(self.counts)}

    def summary_ms(self) -> dict[str, float] | None:
        if not self.n:
            return None
        p50, p99 = self.quantiles_ms(0.5, 0.99)
        return {"p50": p50, "p99": p99, "max": self.max_s * 1e3, "samples": self.n}
