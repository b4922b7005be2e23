"""The companion's MAVLink link over real UDP sockets: MAVLink 2 from the first frame, and
telemetry taken only from the autopilot's own address."""

from __future__ import annotations

import socket
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from mavhelpers import free_port_block, until

from usvlink.errors import EndpointError
from usvlink.mavlink.codec import MAV, DatagramParser
from usvlink.mavlink.link import AutopilotLink
from usvlink.mavlink.signing import generate_key


@pytest.fixture
def autopilot() -> Iterator[tuple[socket.socket, int]]:
    port = free_port_block(1)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", port))
    sock.settimeout(5.0)
    yield sock, port
    sock.close()


def odometry(t_s: float, sysid: int = 1) -> bytes:
    mav = MAV.MAVLink(None, srcSystem=sysid, srcComponent=1)
    msg = mav.odometry_encode(
        int(t_s * 1e6), 1, 8, 0.0, 0.0, 0.0, [1, 0, 0, 0], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
        [float("nan")] + [0.0] * 20, [float("nan")] + [0.0] * 20,
    )  # fmt: skip
    return bytes(msg.pack(mav))


def test_first_frame_is_mavlink2_and_only_the_autopilot_is_heard(
    autopilot: tuple[socket.socket, int],
) -> None:
    sock, port = autopilot
    with AutopilotLink(f"udpout:127.0.0.1:{port}", 1, 191, 1) as link:
        link.heartbeat()
        data, companion = sock.recvfrom(2048)
        assert data[0] == 0xFD  # MAVLink 2 magic
        # another host (127.0.0.2) forges telemetry with an absurd stamp; the autopilot sends real
        forger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        forger.bind(("127.0.0.2", 0))
        forger.sendto(odometry(1e9), companion)
        forger.close()
        sock.sendto(odometry(12.5), companion)
        got: list[float] = []
        until(
            lambda: got.extend(m.time_usec * 1e-6 for m in link.poll()) or bool(got),
            5.0,
            "the autopilot's ODOMETRY",
        )
        assert got == [12.5]


def test_an_unresolvable_autopilot_host_is_one_clear_error() -> None:
    with pytest.raises(EndpointError, match="cannot resolve"):
        AutopilotLink("udpout:no-such-host.invalid:14540", 1, 191, 1)


def test_setup_signing_sends_the_key_to_an_autopilot(
    autopilot: tuple[socket.socket, int], tmp_path: Path
) -> None:
    """What a user runs once, over a trusted link, to give a real ArduPilot the vessel's key."""
    sock, port = autopilot
    key_file = tmp_path / "vessel-1.key"
    key = generate_key(key_file)
    proc = subprocess.run(
        [sys.executable, "-m", "usvlink", "setup-signing", f"udpout:127.0.0.1:{port}",
         str(key_file), "--target-sysid", "2"],
        capture_output=True, text=True, timeout=60, check=True,
    )  # fmt: skip
    assert "SETUP_SIGNING sent" in proc.stdout
    data, _ = sock.recvfrom(2048)
    (msg,) = DatagramParser().parse(data)
    assert msg.get_type() == "SETUP_SIGNING"
    assert (msg.target_system, bytes(msg.secret_key)) == (2, key)
    assert msg.initial_timestamp > 0


def heartbeat(sysid: int = 1) -> bytes:
    mav = MAV.MAVLink(None, srcSystem=sysid, srcComponent=1)
    msg = mav.heartbeat_encode(
        MAV.MAV_TYPE_SURFACE_BOAT, MAV.MAV_AUTOPILOT_ARDUPILOTMEGA,
        MAV.MAV_MODE_FLAG_SAFETY_ARMED | MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0,
        MAV.MAV_STATE_ACTIVE,
    )  # fmt: skip
    return bytes(msg.pack(mav))


def test_every_frame_of_a_datagram_is_read_and_junk_is_counted(
    autopilot: tuple[socket.socket, int],
) -> None:
    """An autopilot may pack several frames into one datagram (ArduPilot's UDP ports buffer
    what a loop tick sends); each one is parsed, in order. Junk is counted and dropped, and a
    frame from another system id in the same datagram is ignored, all in one poll."""
    sock, port = autopilot
    with AutopilotLink(f"udpout:127.0.0.1:{port}", 1, 191, 1) as link:
        link.heartbeat()
        _, companion = sock.recvfrom(2048)
        sock.sendto(
            odometry(1.0) + heartbeat() + odometry(1.02, sysid=7) + odometry(1.04), companion
        )
        sock.sendto(b"\x00junk that is no MAVLink\xff", companion)
        sock.sendto(odometry(1.06), companion)
        got: list[tuple[str, float]] = []

        def heard() -> bool:
            for m in link.poll():
                got.append((m.get_type(), getattr(m, "time_usec", 0) * 1e-6))
            return len(got) >= 4

        until(heard, 5.0, "four messages from the autopilot")
        assert got == [
            ("ODOMETRY", 1.0),
            ("HEARTBEAT", 0.0),
            ("ODOMETRY", 1.04),
            ("ODOMETRY", 1.06),
        ]
        assert link.bad_frames >= 1
        assert link.armed  # the heartbeat in the middle of the datagram was judged
