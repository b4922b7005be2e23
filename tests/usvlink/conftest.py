from __future__ import annotations

from collections.abc import Iterator

import pytest
import zenoh
from mavhelpers import free_port_block

from usvlink.bus.session import BusConfig, open_session


@pytest.fixture
def zenoh_peers() -> Iterator[tuple[zenoh.Session, zenoh.Session]]:
    """Two peer sessions on a loopback port of their own: (the one that listens, the one that
    connects to it)."""
    port = free_port_block(1)
    listen = BusConfig(mode="peer", connect=(), listen=(f"tcp/127.0.0.1:{port}",))
    with (
        open_session(listen) as a,
        open_session(
            BusConfig(mode="peer", connect=(f"tcp/127.0.0.1:{port}",), connect_timeout_s=5.0)
        ) as b,
    ):
        yield a, b
