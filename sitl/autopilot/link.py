"""UDP channels: the sockets the simulated autopilots talk on.

A channel is one bound UDP socket. It answers the peers that sent it a valid MAVLink frame (its
owner calls ``trust``; one byte of junk does not make a peer), at most ``MAX_PEERS`` of them, and,
for the fleet GCS output, also a fixed address.

A flood on the port must not starve the peers that matter (a companion's setpoints): every
trusted peer gets a socket of its own, connected to it and bound to the same port with
SO_REUSEPORT, so that the kernel delivers that peer's datagrams there and a flood from anyone
else fills only the shared socket's buffer. Receiving is bounded per call so that a flood cannot
starve the simulation: past ``parse_budget`` datagrams on the shared socket the rest are
drained unparsed (up to ``drain_budget``) and counted as dropped. SO_REUSEPORT would also let a
second simulator share the port, so the bind is preceded by a plain probe bind that fails, as
ever, when the port is in use.

Every datagram is accounted for by its sender's host (``HostTally``: read, drained unparsed,
taken by the autopilot), and what the kernel dropped before it could be read, when the socket
buffer overflowed, is read back from ``/proc/net/udp`` (``kernel_drops``).
"""

from __future__ import annotations

import errno
import logging
import os
import selectors
import socket
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from usvlink.errors import EndpointError
from usvlink.resources import Closing
from usvlink.scenario import Endpoint

log = logging.getLogger(__name__)

Address = tuple[str, int]
PEER_TIMEOUT_S = 30.0
MAX_DATAGRAM = 65535
#: Trusted peers a channel answers at most (the one heard from longest ago goes first).
MAX_PEERS = 16
RECEIVE_BUFFER_BYTES = 1 << 20
#: Peers are pruned and the send list rebuilt at most this often.
PRUNE_PERIOD_S = 1.0
#: Sender hosts tallied one by one; the rest share ``OTHER_HOSTS``.
MAX_HOSTS = 64
OTHER_HOSTS = "other"
PROC_NET_UDP = Path("/proc/net/udp")


@dataclass
class HostTally:
    """What one sender host's datagrams became."""

    received: int = 0  # read and handed to the parser
    drained: int = 0  # read past the parse budget and dropped unparsed
    taken: int = 0  # gave the autopilot at least one message

    def as_dict(self) -> dict[str, int]:
        return {"received": self.received, "drained": self.drained, "taken": self.taken}


def kernel_drops(socks: list[socket.socket], table: Path = PROC_NET_UDP) -> int | None:
    """Datagrams the kernel dropped on these sockets (a full receive buffer), from the drops
    column of ``/proc/net/udp``; None where the table cannot be read (not Linux)."""
    inodes = {os.fstat(s.fileno()).st_ino for s in socks if s.fileno() >= 0}
    try:
        lines = table.read_text().splitlines()[1:]
    except OSError:
        return None
    total = 0
    for line in lines:
        fields = line.split()
        if len(fields) >= 13 and fields[9].isdigit() and int(fields[9]) in inodes:
            total += int(fields[12])
    return total


def _udp_socket(reuse: bool) -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    if reuse:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER_BYTES)
    return sock


class UdpChannel(Closing):
    def __init__(
        self,
        name: str,
        bind: Endpoint,
        destination: Endpoint | None = None,
        parse_budget: int = 128,
        drain_budget: int = 4096,
        selector: selectors.BaseSelector | None = None,
        key: object = None,
    ) -> None:
        """``selector``, ``key``: where the channel registers the sockets it opens for its
        peers (the owner registers ``sock`` itself)."""
        self.name = name
        probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock = _udp_socket(reuse=True)
        try:
            if bind.port:
                probe.bind((bind.host, bind.port))  # in use: fails as a plain bind does
                probe.close()
            self.sock.bind((bind.host, bind.port))
        except OSError as exc:
            self.sock.close()
            raise EndpointError(
                f"{name}: cannot bind udp {bind}: {exc.strerror} (another sitl running?)"
            ) from exc
        finally:
            probe.close()
        self.sock.setblocking(False)
        self.destination: Address | None = (
            (destination.host, destination.port) if destination else None
        )
        self.peers: dict[Address, float] = {}
        self._own: dict[Address, socket.socket] = {}
        self._selector = selector
        self._key = key
        self._targets: list[Address] | None = None
        self._prune_at = 0.0
        self.parse_budget = parse_budget
        self.drain_budget = drain_budget
        self.dropped_flood = 0
        self.send_errors = 0
        self.sent = 0
        self.received = 0
        self.hosts: dict[str, HostTally] = {}
        self._dropped_own = 0  # kernel drops of peers' sockets closed since

    @property
    def address(self) -> Address:
        host, port = self.sock.getsockname()
        return str(host), int(port)

    def fileno(self) -> int:
        return self.sock.fileno()

    def receive(self) -> Iterator[tuple[Address, bytes]]:
        """Datagrams waiting now: each trusted peer's own socket, then the shared one (at most
        ``parse_budget``, the rest of a backlog drained and counted)."""
        for addr, sock in list(self._own.items()):
            for _ in range(self.parse_budget):
                data = self._recv_from(sock)
                if data is None:
                    break
                if data:
                    self.received += 1
                    self.tally(addr).received += 1
                    yield addr, data
        for _ in range(self.parse_budget):
            got = self._recv()
            if got is None:
                return
            if got[1]:
                self.received += 1
                self.tally(got[0]).received += 1
                yield got
        for _ in range(self.drain_budget):
            got = self._recv()
            if got is None:
                return
            self.dropped_flood += 1
            self.tally(got[0]).drained += 1

    def tally(self, addr: Address) -> HostTally:
        """The tally of ``addr``'s host."""
        host = addr[0]
        found = self.hosts.get(host)
        if found is None:
            if len(self.hosts) >= MAX_HOSTS:
                host = OTHER_HOSTS
            found = self.hosts.setdefault(host, HostTally())
        return found

    def kernel_drops(self) -> int | None:
        """What the kernel dropped on this channel's sockets so far."""
        now = kernel_drops([self.sock, *self._own.values()])
        return None if now is None else now + self._dropped_own

    def _recv(self) -> tuple[Address, bytes] | None:
        """One datagram of the shared socket; None when none waits; no bytes after an error."""
        try:
            data, addr = self.sock.recvfrom(MAX_DATAGRAM)
        except BlockingIOError:
            return None
        except OSError as exc:  # ICMP errors surface here on some systems
            self._receive_error(exc)
            return ("", 0), b""
        return addr, data

    def _recv_from(self, sock: socket.socket) -> bytes | None:
        try:
            return sock.recv(MAX_DATAGRAM)
        except BlockingIOError:
            return None
        except OSError as exc:
            self._receive_error(exc)
            return b""

    def _receive_error(self, exc: OSError) -> None:
        if exc.errno not in (errno.ECONNREFUSED, errno.EHOSTUNREACH):
            log.warning("%s: receive failed: %s", self.name, exc)

    def trust(self, addr: Address) -> None:
        """``addr`` sent a valid frame: answer it from now on, on a socket of its own."""
        peers = self.peers
        if addr not in peers and addr[1]:
            self._targets = None
            if len(peers) >= MAX_PEERS:
                self._forget(min(peers, key=peers.__getitem__))
            self._open_own(addr)
        peers[addr] = time.monotonic()

    def _open_own(self, addr: Address) -> None:
        sock = _udp_socket(reuse=True)
        try:
            sock.bind(self.address)
            sock.connect(addr)
        except OSError as exc:
            sock.close()
            log.warning("%s: no socket of its own for %s: %s", self.name, addr, exc)
            return
        sock.setblocking(False)
        self._own[addr] = sock
        if self._selector is not None:
            self._selector.register(sock, selectors.EVENT_READ, self._key)

    def _forget(self, addr: Address) -> None:
        self.peers.pop(addr, None)
        sock = self._own.pop(addr, None)
        if sock is not None:
            self._dropped_own += kernel_drops([sock]) or 0
            if self._selector is not None:
                self._selector.unregister(sock)
            sock.close()
        self._targets = None

    def _current_targets(self) -> list[Address]:
        now = time.monotonic()
        if self._targets is None or now >= self._prune_at:
            for a in [a for a, seen in self.peers.items() if now - seen > PEER_TIMEOUT_S]:
                self._forget(a)
            targets = list(self.peers)
            if self.destination is not None and self.destination not in self.peers:
                targets.append(self.destination)
            self._targets = targets
            self._prune_at = now + PRUNE_PERIOD_S
        return self._targets

    def send(self, data: bytes) -> None:
        """To every trusted peer heard from lately, and the fixed destination."""
        for addr in self._current_targets():
            try:
                self.sock.sendto(data, addr)
                self.sent += 1
            except OSError:
                self.send_errors += 1

    def close(self) -> None:
        for addr in list(self._own):
            self._forget(addr)
        self.sock.close()
