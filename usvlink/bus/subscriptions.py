"""Subscribers whose callbacks are known to be finished when they are closed.

Zenoh calls a subscriber's Python callback from a thread of its own, which takes the GIL for
each sample, and releases the callback (its ``drop``) after the last one. ``undeclare`` and
``Session.close`` return without waiting for either. A thread that takes the GIL while the
interpreter is shutting down is ended by CPython with ``pthread_exit``; when that forced unwind
runs through Rust's frames, which catch it, glibc prints ``FATAL: exception not rethrown`` and
aborts the process as it exits.

``Subscriptions.close`` (``release``) undeclares every subscriber and then waits until Zenoh
has dropped each callback, which it does after the callback's last call has returned: a
process that closes its subscriptions before it exits has no Zenoh thread left to enter Python.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import Any

import zenoh

from usvlink.resources import Closing

log = logging.getLogger(__name__)

#: how long ``close`` waits for Zenoh to drop the callbacks
DROP_TIMEOUT_S = 2.0


class Subscriptions(Closing):
    """The subscribers one component declared, closed together (a context manager)."""

    def __init__(self, session: zenoh.Session, in_order: bool = False) -> None:
        """``in_order``: run the callbacks in Zenoh's receiving thread (``indirect=False``),
        so that samples from one sender reach them in the order it sent them, across keys;
        otherwise each subscriber's callbacks run in a thread of its own."""
        self._session = session
        self._in_order = in_order
        self._subs: list[Any] = []
        self._dropped: list[threading.Event] = []

    def _handler(self, callback: Callable[[zenoh.Sample], Any]) -> zenoh.handlers.Callback:
        dropped = threading.Event()
        self._dropped.append(dropped)
        return zenoh.handlers.Callback(callback, dropped.set, indirect=not self._in_order)

    def subscribe(self, key: str, callback: Callable[[zenoh.Sample], Any]) -> None:
        """Samples on ``key`` to ``callback`` (called in a Zenoh thread)."""
        self._subs.append(self._session.declare_subscriber(key, self._handler(callback)))

    def liveliness(
        self, key: str, callback: Callable[[zenoh.Sample], Any], history: bool = True
    ) -> None:
        """Liveliness tokens appearing and going on ``key`` to ``callback``."""
        self._subs.append(
            self._session.liveliness().declare_subscriber(
                key, self._handler(callback), history=history
            )
        )

    def close(self) -> None:
        self.release(DROP_TIMEOUT_S)

    def release(self, timeout_s: float) -> bool:
        """Undeclare every subscriber, then wait until each callback has been dropped; true
        when all were within ``timeout_s``. Safe to call twice."""
        subs, self._subs = self._subs, []
        for sub in subs:
            try:
                sub.undeclare()
            except zenoh.ZError as exc:  # the session went first: its close drops them too
                log.debug("undeclare: %s", exc)
        deadline = time.monotonic() + timeout_s
        pending = [e for e in self._dropped if not e.wait(max(0.0, deadline - time.monotonic()))]
        if pending:
            log.warning("%d Zenoh callbacks not dropped within %.1f s", len(pending), timeout_s)
        return not pending
