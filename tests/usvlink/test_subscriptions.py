"""Subscriptions: closing waits until Zenoh has released every callback, so no Zenoh thread is
inside Python once a process closes them and exits."""

from __future__ import annotations

import subprocess
import sys
import textwrap
import threading

import zenoh
from mavhelpers import free_port_block

from usvlink.bus.session import BusConfig, open_session
from usvlink.bus.subscriptions import Subscriptions


def test_close_waits_for_a_callback_in_flight(
    zenoh_peers: tuple[zenoh.Session, zenoh.Session],
) -> None:
    publisher, subscriber = zenoh_peers
    entered, release = threading.Event(), threading.Event()
    order: list[str] = []

    def slow(_sample: zenoh.Sample) -> None:
        entered.set()
        release.wait(10.0)
        order.append("callback returned")

    subs = Subscriptions(subscriber)
    subs.subscribe("test/**", slow)
    pub = publisher.declare_publisher("test/x")
    for _ in range(1000):  # until the subscription has matched and a sample is in
        pub.put(b"x")
        if entered.wait(0.01):
            break
    assert entered.is_set()
    # the callback is still running: Zenoh has not released it
    assert subs.release(timeout_s=0.2) is False
    release.set()
    assert subs.release(timeout_s=2.0) is True
    order.append("closed")
    assert order[0] == "callback returned" and order[-1] == "closed"
    pub.undeclare()


def test_liveliness_subscriptions_close_the_same_way(
    zenoh_peers: tuple[zenoh.Session, zenoh.Session],
) -> None:
    publisher, subscriber = zenoh_peers
    seen = threading.Event()
    with Subscriptions(subscriber) as subs:
        subs.liveliness("alive/**", lambda _s: seen.set())
        token = publisher.liveliness().declare_token("alive/1")
        assert seen.wait(10.0)
        assert subs.release(timeout_s=2.0) is True
        token.undeclare()


def test_a_process_closing_under_a_flood_exits_cleanly() -> None:
    """A subscriber process takes a flood of samples and exits right after closing: exit 0,
    no fatal message, every time (20 runs)."""
    port = free_port_block(1)
    script = textwrap.dedent(
        f"""
        import threading
        from usvlink.bus.session import BusConfig, open_session
        from usvlink.bus.subscriptions import Subscriptions
        got = threading.Event()
        cfg = BusConfig(mode="peer", connect=("tcp/127.0.0.1:{port}",), connect_timeout_s=5.0)
        with open_session(cfg) as s, Subscriptions(s) as subs:
            for _ in range(4):
                subs.subscribe("flood/**", lambda _x: got.set())
            assert got.wait(10.0)
        """
    )
    stop = threading.Event()
    listen = BusConfig(mode="peer", connect=(), listen=(f"tcp/127.0.0.1:{port}",))
    with open_session(listen) as source:
        pub = source.declare_publisher("flood/x")

        def flood() -> None:
            while not stop.is_set():
                pub.put(b"y" * 64)

        flooder = threading.Thread(target=flood)
        flooder.start()
        try:
            for run in range(20):
                proc = subprocess.run(
                    [sys.executable, "-c", script], capture_output=True, text=True, timeout=60
                )
                assert proc.returncode == 0, (run, proc.stderr)
                assert "FATAL" not in proc.stderr, (run, proc.stderr)
        finally:
            stop.set()
            flooder.join()
        pub.undeclare()
