"""LockstepClock: a follower's wait for the simulator's lockstep tick, on real Zenoh sessions
on loopback: it ends on the tick, after every in-order delivery sent before the tick, or at its
timeout; ticks not from the simulator are counted and dropped."""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Iterator

import pytest
import zenoh

from usvlink.bus.codec import LockstepTick, encode_tick
from usvlink.bus.lockstep import NUDGE_S, LockstepClock
from usvlink.bus.subscriptions import Subscriptions

CLOCK = "test/lockstep/clock"
RADIO = "test/radio/state"


def _tick(t_s: float, vessel_id: int = 0) -> bytes:
    return encode_tick(LockstepTick(vessel_id, t_s))


def _until_matched(clock: LockstepClock, pub: zenoh.Publisher) -> None:
    """Publish t = 0 until the clock has heard it (the subscription has matched)."""
    deadline = time.monotonic() + 10.0
    while not clock.wait_until(0.0, 0.05):
        assert time.monotonic() < deadline, "the clock never heard the simulator"
        pub.put(_tick(0.0))


@contextlib.contextmanager
def matched_clock(
    peers: tuple[zenoh.Session, zenoh.Session], nudge_s: float = NUDGE_S
) -> Iterator[tuple[LockstepClock, zenoh.Publisher]]:
    """The companion's clock and the simulator's publisher of it, once they have matched."""
    sim, companion = peers
    pub = sim.declare_publisher(CLOCK)
    try:
        with LockstepClock(companion, CLOCK, nudge_s=nudge_s) as clock:
            _until_matched(clock, pub)
            yield clock, pub
    finally:
        pub.undeclare()


def test_the_wait_ends_on_the_tick_that_says_t(
    zenoh_peers: tuple[zenoh.Session, zenoh.Session],
) -> None:
    with matched_clock(zenoh_peers) as (clock, pub):
        sender = threading.Timer(0.05, lambda: pub.put(_tick(0.02)))
        sender.start()
        try:
            # the tick comes while the wait is blocked in Zenoh's ring buffer
            assert clock.wait_until(0.02, timeout_s=10.0)
        finally:
            # the put may still be returning when the tick is read: the publisher is not
            # undeclared under it (zenoh-python: "RuntimeError: Already borrowed", CI on 4504aeb)
            sender.join(timeout=10.0)
        assert clock.t_s == pytest.approx(0.02)
        assert clock.wait_until(0.01, timeout_s=0.0)  # already past: no wait at all


def test_a_wait_without_its_tick_times_out(
    zenoh_peers: tuple[zenoh.Session, zenoh.Session],
) -> None:
    with matched_clock(zenoh_peers, nudge_s=0.05) as (clock, _):
        start = time.monotonic()
        assert not clock.wait_until(1.0, timeout_s=0.3)  # the watchdog woke the blocked read
        assert time.monotonic() - start >= 0.3
        assert clock.t_s == 0.0


def test_the_tick_is_read_after_every_delivery_sent_before_it(
    zenoh_peers: tuple[zenoh.Session, zenoh.Session],
) -> None:
    """What lockstep's determinism rests on: the radio's deliveries up to t, taken by in-order
    callbacks, are all in when the wait for t ends."""
    sim, companion = zenoh_peers
    clock_pub, radio_pub = sim.declare_publisher(CLOCK), sim.declare_publisher(RADIO)
    heard: list[float] = []
    with (
        Subscriptions(companion, in_order=True) as subs,
        LockstepClock(companion, CLOCK) as clock,
    ):
        subs.subscribe(RADIO, lambda s: heard.append(float(s.payload.to_bytes().decode())))
        _until_matched(clock, clock_pub)
        deadline = time.monotonic() + 10.0
        while not heard:  # the radio's subscription has matched too
            assert time.monotonic() < deadline
            radio_pub.put(b"0")
            clock.wait_until(0.0, 0.01)
        for k in range(1, 301):
            t = 0.005 * k
            radio_pub.put(f"{t}".encode())
            clock_pub.put(_tick(t))
            assert clock.wait_until(t, timeout_s=10.0)
            assert heard[-1] == t  # the delivery's callback returned before the tick was read
    radio_pub.undeclare()
    clock_pub.undeclare()


def test_ticks_not_from_the_simulator_are_counted_and_dropped(
    zenoh_peers: tuple[zenoh.Session, zenoh.Session],
) -> None:
    with matched_clock(zenoh_peers) as (clock, pub):
        pub.put(_tick(5.0, vessel_id=3))  # a companion's tick on the simulator's key
        pub.put(b"\x00garbage")
        pub.put(_tick(0.5))
        assert clock.wait_until(0.5, timeout_s=10.0)
        assert clock.t_s == 0.5
        assert clock.bad == 2
