"""A vessel's UDP channel accounts for every datagram: read, drained, or dropped by the kernel,
by the sender's host; and the radio for every message, by link."""

from __future__ import annotations

import socket
from collections.abc import Iterator

import numpy as np
import pytest

from sitl.autopilot.link import MAX_HOSTS, OTHER_HOSTS, UdpChannel
from sitl.comms import LinkModel
from sitl.radio import Radio
from usvlink.scenario import Endpoint


@pytest.fixture
def channel() -> Iterator[UdpChannel]:
    with UdpChannel("test", Endpoint("127.0.0.1", 0), parse_budget=8, drain_budget=16) as ch:
        yield ch


def _sender(host: str) -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind((host, 0))
    return s


def _drain(ch: UdpChannel) -> int:
    """Read until nothing waits; the datagrams handed out (each call's budget applies)."""
    handed = 0
    while True:
        before = ch.received + ch.dropped_flood
        handed += sum(1 for _ in ch.receive())
        if ch.received + ch.dropped_flood == before:
            return handed


def test_every_datagram_is_read_drained_or_dropped_by_the_kernel(channel: UdpChannel) -> None:
    # a flood that overflows the receive buffer before anything is read: datagrams of 60 kB
    # against a buffer of about 2 MB (the kernel doubles what was asked)
    sent = 200
    with _sender("127.0.0.2") as s:
        for _ in range(sent):
            s.sendto(b"\xfd" * 60_000, channel.address)
    handed = _drain(channel)
    tally = channel.hosts["127.0.0.2"]
    drops = channel.kernel_drops()
    assert drops is not None and drops > 0, "the flood did not overflow the buffer"
    assert tally.received == handed
    assert tally.drained > 0  # past the parse budget, thrown away unparsed
    assert tally.received + tally.drained + drops == sent
    assert tally.taken == 0 and not channel.peers  # nothing trusted for bytes alone


def test_senders_are_tallied_by_host_with_a_bound(channel: UdpChannel) -> None:
    with _sender("127.0.0.3") as s:
        s.sendto(b"x", channel.address)
    with _sender("127.0.0.4") as s:
        s.sendto(b"y", channel.address)
    _drain(channel)
    assert channel.hosts["127.0.0.3"].received == 1
    assert channel.hosts["127.0.0.4"].received == 1
    for k in range(MAX_HOSTS + 5):
        channel.tally((f"127.1.{k // 250}.{k % 250 + 1}", 1))
    assert len(channel.hosts) == MAX_HOSTS + 1  # the rest share one tally
    assert OTHER_HOSTS in channel.hosts


def test_the_radio_counts_every_link() -> None:
    radio = Radio(10.0, LinkModel(loss_probability=0.5, seed=3))
    positions = np.array([[0.0, 0.0], [3.0, 0.0], [50.0, 0.0]])
    for k in range(1000):
        radio.offer(0, "usv/0/state", b"s", k * 0.01, positions)
        radio.due(k * 0.01)
    links = radio.links
    assert radio.offered_by[0] == 1000
    assert links[0, 2, "out_of_range"] == 1000
    delivered, lost = links[0, 1, "delivered"], links[0, 1, "lost"]
    assert delivered + lost == 1000
    assert 400 < delivered < 600  # binomial(1000, 0.5): 6 sigma
    assert radio.delivered == delivered and radio.lost == lost
