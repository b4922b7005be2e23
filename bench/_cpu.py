"""A fleet's CPU by process, read from /proc while it runs (``bench/lockstep.py``,
``bench/fleet_scale.py``): the simulator is the process the bench started, its companions the
rest of the tree."""

from __future__ import annotations

import sys
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sitl.supervisor import tree_cpu_by_pid

#: how often the per-process CPU is read
POLL_S = 0.2


class Readings:
    """The process tree's CPU by process, read every ``POLL_S`` with the monotonic time."""

    def __init__(self, pid: int) -> None:
        self.pid = pid
        self.rows: list[tuple[float, dict[int, float]]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while not self._stop.is_set():
            self.rows.append((time.monotonic(), tree_cpu_by_pid(self.pid)))
            self._stop.wait(POLL_S)

    def __enter__(self) -> Readings:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()

    def split(self, start: dict[int, float], until: float) -> tuple[float, float]:
        """The simulator's and the companions' CPU seconds from ``start`` to the last reading
        of each process at or before ``until``."""
        last: dict[int, float] = {}
        for t, by_pid in self.rows:
            if t <= until:
                last.update(by_pid)
        sim = last.get(self.pid, 0.0) - start.get(self.pid, 0.0)
        companions = sum(c - start.get(p, 0.0) for p, c in last.items() if p != self.pid)
        return sim, companions

    def steady_ms_per_s(self, settle_s: float, end_s: float) -> tuple[float, float]:
        """The simulator's CPU, and its companions' on average, in ms per wall second: each
        process from ``settle_s`` after the last companion first appeared (their start-up
        done) to ``end_s`` before the last reading (their shutdown not begun). NaN for what
        the window does not cover."""
        if not self.rows:
            return float("nan"), float("nan")
        first_seen: dict[int, float] = {}
        for t, by_pid in self.rows:
            for p in by_pid:
                first_seen.setdefault(p, t)
        begin = max(first_seen.values()) + settle_s
        finish = self.rows[-1][0] - end_s
        window = [(t, by_pid) for t, by_pid in self.rows if begin <= t <= finish]
        if len(window) < 2:
            return float("nan"), float("nan")
        (t0, a), (t1, b) = window[0], window[-1]
        rates = {p: (b[p] - a[p]) / (t1 - t0) * 1e3 for p in a if p in b}
        sim = rates.pop(self.pid, float("nan"))
        companions = sum(rates.values()) / len(rates) if rates else float("nan")
        return sim, companions
