"""The simulator's side of the bus in lockstep, on a real router session and a companion-like
client on loopback: the answers as they come, and the diagnostics read by the loop."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh
from mavhelpers import free_port_block, until

from sitl.bus import SimBus
from sitl.scenario import load_world
from sitl.synthetic import with_ports
from usvlink.bus import keys
from usvlink.bus.codec import VesselState, encode_diag, encode_state
from usvlink.bus.session import BusConfig, open_session

FLEET = (0, 1, 2, 3)


@pytest.fixture
def bus_and_client(tmp_path: Path, case2_path: Path) -> Iterator[tuple[SimBus, zenoh.Session]]:
    """A lockstep SimBus of Case 2 on a port of its own, and a client session with every
    vessel's liveliness token declared (as four companions would)."""
    base = free_port_block(7)
    config = tmp_path / "case2.toml"
    config.write_text(with_ports(case2_path.read_text(), base))
    world = load_world(config)
    with contextlib.closing(SimBus(world, lockstep=True)) as bus:
        bus.utc_epoch_us = 0  # simulated t = 0 at the Unix epoch: a state's stamp is its t
        client = BusConfig(
            mode="client", connect=(f"tcp/127.0.0.1:{base + 5}",), connect_timeout_s=5.0
        )
        with open_session(client) as session:
            tokens = [session.liveliness().declare_token(keys.alive(v)) for v in FLEET]
            until(lambda: bus.alive() == set(FLEET), 10.0, "the four tokens seen")
            yield bus, session
            for token in tokens:
                token.undeclare()


def state(vid: int, t_s: float) -> bytes:
    return encode_state(VesselState(vid, 1, t_s, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))


def test_each_answer_is_handed_on_while_the_others_are_still_awaited(
    bus_and_client: tuple[SimBus, zenoh.Session],
) -> None:
    bus, session = bus_and_client
    awaited = {v: 0.02 for v in FLEET}
    for v in (2, 0, 3):
        session.put(keys.state(v), state(v, 0.02))
    handed: list[list[int]] = []

    def on_answered(ids: list[int]) -> None:
        handed.append(sorted(ids))
        if len(handed) == 1:
            session.put(keys.state(1), state(1, 0.02))  # the last one, only now

    late = bus.await_answers(awaited, 5.0, lambda: False, on_answered)
    assert late == []
    early = [v for ids in handed for v in ids]
    assert sorted(early) == [0, 2, 3], handed  # each once, and never the last one
    assert 1 not in early


def test_an_answer_that_does_not_come_is_reported_late(
    bus_and_client: tuple[SimBus, zenoh.Session],
) -> None:
    bus, session = bus_and_client
    for v in (0, 1, 2):
        session.put(keys.state(v), state(v, 0.04))
    handed: list[int] = []
    late = bus.await_answers({v: 0.04 for v in FLEET}, 0.3, lambda: False, handed.extend)
    assert late == [3]
    assert sorted(handed) == [0, 1, 2]


def test_diagnostics_are_read_by_the_loop_in_order_and_garbled_ones_dropped(
    bus_and_client: tuple[SimBus, zenoh.Session],
) -> None:
    bus, session = bus_and_client
    for k in range(5):
        session.put(keys.diag(1), encode_diag({"vessel": 1, "t_s": 0.1 * k, "final": False}))
    session.put(keys.diag(2), b"{not json")
    session.put(keys.diag(1), encode_diag({"vessel": 1, "t_s": 0.5, "final": True}))
    assert bus.await_final_diagnostics({1}, 5.0) == set()
    assert [round(row[0], 6) for row in bus.diag_rows[1]] == [0.0, 0.1, 0.2, 0.3, 0.4, 0.5]
    assert 2 not in bus.diag_rows
    assert bus.diag[1]["final"] is True


def test_the_wait_for_last_diagnostics_names_the_silent(
    bus_and_client: tuple[SimBus, zenoh.Session],
) -> None:
    bus, session = bus_and_client
    session.put(keys.diag(0), encode_diag({"vessel": 0, "t_s": 1.0, "final": True}))
    assert bus.await_final_diagnostics({0, 3}, 0.5) == {3}
