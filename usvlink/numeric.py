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
    """Ages in 1 ms bins over a whole run (p50 and p99 to the bin, the maximum exact)."""

    BINS = 10_000  # 10 s; older ones share the last bin

    def __init__(self) -> None:
        self.counts = np.zeros(self.BINS, dtype=np.int64)
        self.n = 0
        self.max_s = -math.inf

    def add(self, age_s: float) -> None:
        # ages are differences of whole-microsecond stamps in floating point: 5 ms comes out
        # as 4.99999999999545 ms, which belongs in the 5 ms bin, not the 4 ms one
        k = min(self.BINS - 1, max(0, math.floor(age_s * 1e3 + AGE_SLACK_MS)))
        self.counts[k] += 1
        self.n += 1
        self.max_s = max(self.max_s, age_s)

    def quantile_ms(self, q: float) -> float:
        """The bin (ms) in which the q-quantile lies."""
        cumulative = np.cumsum(self.counts)
        return float(np.searchsorted(cumulative, q * self.n))

    def count_by_ms(self) -> dict[str, int]:
        """The count in each non-empty 1 ms bin, by the bin's lower edge in ms."""
        return {str(int(k)): int(self.counts[k]) for k in np.flatnonzero(self.counts)}

    def summary_ms(self) -> dict[str, float] | None:
        if not self.n:
            return None
        return {
            "p50": self.quantile_ms(0.5),
            "p99": self.quantile_ms(0.99),
            "max": self.max_s * 1e3,
            "samples": self.n,
        }
