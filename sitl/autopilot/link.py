"""UDP channels: the sockets the simulated autopilots talk on.

A channel is one bound UDP socket. It answers every peer that has sent to it (a companion and
ground stations at once) and, for the fleet GCS output, also sends to a fixed address. Receiving
is bounded per call so that a flood cannot starve the simulation: past ``parse_budget`` datagrams
the rest are drained unparsed and counted as dropped.
"""

from __future__ import annotations

import errno
import logging
import socket
import time
from collections.abc import Iterator

from usvlink.errors import EndpointError
from usvlink.resources import Closing
from usvlink.scenario import Endpoint

log = logging.getLogger(__name__)

Address = tuple[str, int]
PEER_TIMEOUT_S = 30.0
MAX_DATAGRAM = 65535


class UdpChannel(Closing):
    def __init__(
        self,
        name: str,
        bind: Endpoint,
        destination: Endpoint | None = None,
        parse_budget: int = 128,
        drain_budget: int = 4096,
    ) -> None:
        self.name = name
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        try:
            self.sock.bind((bind.host, bind.port))
        except OSError as exc:
            self.sock.close()
            raise EndpointError(
                f"{name}: cannot bind udp {bind}: {exc.strerror} (another sitl running?)"
            ) from exc
        self.sock.setblocking(False)
        self.destination: Address | None = (
            (destination.host, destination.port) if destination else None
        )
        self.peers: dict[Address, float] = {}
        self._targets: list[Address] | None = None
        self._prune_at = 0.0
        self.parse_budget = parse_budget
        self.drain_budget = drain_budget
        self.dropped_flood = 0
        self.send_errors = 0
        self.sent = 0
        self.received = 0

    @property
    def address(self) -> Address:
        host, port = self.sock.getsockname()
        return str(host), int(port)

    def fileno(self) -> int:
        return self.sock.fileno()

    def receive(self) -> Iterator[tuple[Address, bytes]]:
        """Datagrams waiting now, at most ``parse_budget``; a backlog beyond it is dropped."""
        now = time.monotonic()
        peers = self.peers
        for _ in range(self.parse_budget):
            try:
                data, addr = self.sock.recvfrom(MAX_DATAGRAM)
            except BlockingIOError:
                return
            except OSError as exc:  # ICMP errors surface here on some systems
                if exc.errno not in (errno.ECONNREFUSED, errno.EHOSTUNREACH):
                    log.warning("%s: receive failed: %s", self.name, exc)
                continue
            self.received += 1
            if addr not in peers:
                self._targets = None
            peers[addr] = now
            yield addr, data
        for _ in range(self.drain_budget):
            try:
                self.sock.recvfrom(MAX_DATAGRAM)
            except (BlockingIOError, OSError):
                return
            self.dropped_flood += 1

    def _current_targets(self) -> list[Address]:
        now = time.monotonic()
        if self._targets is None or now >= self._prune_at:
            for a in [a for a, seen in self.peers.items() if now - seen > PEER_TIMEOUT_S]:
                del self.peers[a]
            targets = list(self.peers)
            if self.destination is not None and self.destination not in self.peers:
                targets.append(self.destination)
            self._targets = targets
            self._prune_at = now + 1.0
        return self._targets

    def send(self, data: bytes) -> None:
        """To every peer heard from lately, and the fixed destination."""
        for addr in self._current_targets():
            try:
                self.sock.sendto(data, addr)
                self.sent += 1
            except OSError:
                self.send_errors += 1

    def close(self) -> None:
        self.sock.close()
