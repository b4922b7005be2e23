"""The simulator's lockstep clock, as a follower's companion waits on it.

In lockstep the simulator publishes, after every radio delivery and sensor report due up to
simulated time t, a tick that says t (``keys.LOCKSTEP_CLOCK``). A follower that has read its
ODOMETRY stamped t waits for that tick before it takes the sample: everything the radio
delivered by t is then in.

The ticks go into a ring buffer in Zenoh (a ``RingChannel``, never blocking Zenoh's receiving
thread; only the newest tick matters) and are read by the waiting thread itself. No Python
callback runs for them: a callback would take the GIL in Zenoh's thread once a sample, and
contend for it with the thread that is taking the sample. Samples on one session are pushed in
the order they arrived, after the callbacks of the ones before them have returned, so a tick
read here comes after every delivery sent before it (the radio's subscriptions run in order,
``Subscriptions(in_order=True)``).

A blocked read is woken every ``nudge_s`` by a watchdog thread with a session-local empty
sample on the same key (``Nudger``), so that the wait can end at its timeout and the process's
signal handlers run; the watchdog sleeps while nobody waits. The simulator reads its
companions' answers the same way (``sitl/bus.py``).
"""

from __future__ import annotations

import contextlib
import logging
import math
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import zenoh

from usvlink.bus.codec import PayloadError, decode_tick
from usvlink.resources import Closing

log = logging.getLogger(__name__)

#: ticks kept while nobody reads them (the newest matters; the oldest go first)
RING_CAPACITY = 16
#: how often a blocked wait is woken to look at its timeout (and at signals)
NUDGE_S = 0.1
#: the simulator's id on its ticks
SIMULATOR_ID = 0


class Nudger(Closing):
    """Wakes a thread blocked reading a Zenoh channel of ``session`` subscribed to ``key``: an
    empty, session-local sample on ``key``, at once (``nudge``) and every ``period_s`` while a
    read is blocked (``blocked``). Readers take an empty sample for a nudge, not for data."""

    def __init__(self, session: zenoh.Session, key: str, period_s: float = NUDGE_S) -> None:
        self._session = session
        self._key = key
        self._period_s = period_s
        self._blocked_since: float | None = None
        self._stop = threading.Event()
        self._watchdog = threading.Thread(target=self._watch, name=f"nudge:{key}", daemon=True)
        self._watchdog.start()

    @contextlib.contextmanager
    def blocked(self) -> Iterator[None]:
        """Around a blocking read: woken every ``period_s`` until it returns."""
        self._blocked_since = time.monotonic()
        try:
            yield
        finally:
            self._blocked_since = None

    def recv(
        self, sub: Any, deadline: float, should_stop: Callable[[], bool] | None = None
    ) -> zenoh.Sample | None:
        """The next sample of ``sub``, a Zenoh channel subscribed to ``key`` (an empty one is
        a nudge), blocking until one comes; None if none is there once ``deadline``
        (``time.monotonic``) has passed, or ``should_stop()`` says so before blocking."""
        sample = sub.try_recv()
        if sample is not None:
            return sample
        if time.monotonic() >= deadline or (should_stop is not None and should_stop()):
            return None
        with self.blocked():
            return sub.recv()

    def nudge(self) -> None:
        try:
            self._session.put(self._key, b"", allowed_destination=zenoh.Locality.SESSION_LOCAL)
        except zenoh.ZError as exc:  # the session is closing
            log.debug("nudge %s: %s", self._key, exc)

    def _watch(self) -> None:
        while not self._stop.wait(self._period_s):
            since = self._blocked_since
            if since is not None and time.monotonic() - since >= self._period_s:
                self.nudge()

    def close(self) -> None:
        self._stop.set()
        self._watchdog.join()


class LockstepClock(Closing):
    """The simulated time the simulator has published up to, ``t_s``, waited on by one thread.

    ``t_s`` is the newest tick's time (the simulator's clock only restarts with a new run).
    Ticks that do not decode, or say they are from someone other than the simulator, are
    counted in ``bad`` and dropped."""

    def __init__(self, session: zenoh.Session, key: str, nudge_s: float = NUDGE_S) -> None:
        self.t_s = -math.inf
        self.bad = 0
        self._sub = session.declare_subscriber(key, zenoh.handlers.RingChannel(RING_CAPACITY))
        self._nudger = Nudger(session, key, nudge_s)

    def wait_until(self, t_s: float, timeout_s: float) -> bool:
        """Until the simulator's tick says ``t_s`` (true) or ``timeout_s`` of wall time has
        passed without it (false)."""
        deadline = time.monotonic() + timeout_s
        while self.t_s < t_s - 1e-9:
            sample = self._nudger.recv(self._sub, deadline)
            if sample is None:
                return False
            self._take(sample)
        return True

    def _take(self, sample: zenoh.Sample) -> None:
        payload = sample.payload.to_bytes()
        if not payload:
            return  # the watchdog's nudge
        try:
            tick = decode_tick(payload)
        except PayloadError:
            self.bad += 1
            return
        if tick.vessel_id != SIMULATOR_ID:
            self.bad += 1
            return
        self.t_s = tick.t_s

    def close(self) -> None:
        self._nudger.close()
        try:
            self._sub.undeclare()
        except zenoh.ZError as exc:  # the session went first: its close drops it too
            log.debug("undeclare: %s", exc)
