"""The companion's link to its autopilot: a pymavlink connection chosen by connection string.

``udpout:127.0.0.1:14541`` for the simulator, ``/dev/ttyACM0,115200`` or ``udpin:...`` for a
real autopilot: nothing here knows which.
"""

from __future__ import annotations

import logging
import socket
from collections.abc import Iterator
from typing import Any

from pymavlink import mavutil

from usvlink.errors import EndpointError
from usvlink.mavlink.codec import MAV, NO_SAMPLE_TAG, MAVLink, RoverMode, axis_from_unit
from usvlink.mavlink.signing import advance_signing_clock, sign_outgoing
from usvlink.resources import Closing

log = logging.getLogger(__name__)


def connect_to_peer(conn: Any) -> None:
    """Connect a ``udpout`` socket to its autopilot: the kernel then drops every datagram from
    any other address, so nobody else can feed the companion telemetry."""
    host, port = conn.destination_addr
    try:
        peer = (socket.gethostbyname(host), int(port))
    except OSError as exc:
        conn.close()
        raise EndpointError(f"cannot resolve the autopilot's host {host!r}: {exc}") from exc
    conn.port.connect(peer)
    conn.destination_addr = peer
    conn.resolved_destination_addr = peer[0]


def open_mavlink2(connection: str, sysid: int, compid: int) -> Any:
    """A pymavlink connection that speaks MAVLink 2 from its first frame.

    pymavlink starts in MAVLink 1 unless the process environment says otherwise, and switches
    when it first hears a MAVLink 2 frame; a library must not change the environment, so the
    connection's packer is replaced by the MAVLink 2 dialect's instead."""
    conn = mavutil.mavlink_connection(
        connection, source_system=sysid, source_component=compid, dialect="ardupilotmega"
    )
    if isinstance(conn, mavutil.mavudp) and not conn.udp_server and not conn.broadcast:
        connect_to_peer(conn)
    conn.mav = MAVLink(conn, srcSystem=sysid, srcComponent=compid)
    conn.mav.robust_parsing = True
    conn.WIRE_PROTOCOL_VERSION = "2.0"
    conn.first_byte = False
    return conn


class AutopilotLink(Closing):
    """The companion's MAVLink link to its vessel's autopilot (``target_sysid``)."""

    def __init__(
        self,
        connection: str,
        sysid: int,
        compid: int,
        target_sysid: int,
        signing_key: bytes | None = None,
    ) -> None:
        """``signing_key``: sign every frame sent, refuse telemetry not signed with it."""
        try:
            self.conn: Any = open_mavlink2(connection, sysid, compid)
        except EndpointError:
            raise
        except Exception as exc:  # pymavlink raises whatever the transport raises
            raise EndpointError(f"cannot open MAVLink connection {connection!r}: {exc}") from exc
        if signing_key is not None:
            sign_outgoing(self.conn.mav, signing_key, link_id=0)
        self.target = target_sysid
        self.mode: int | None = None
        self.armed = False
        self.failsafe = False
        self.last_heartbeat_s: float | None = None
        self.bad_frames = 0
        self._pending_mode: int | None = None
        self._pending_arm: bool | None = None

    def fileno(self) -> int:
        return int(self.conn.fd) if getattr(self.conn, "fd", None) is not None else -1

    def _waiting(self) -> Iterator[Any]:
        """Every message waiting now (non-blocking), as pymavlink parses it.

        Over UDP each datagram waiting is read whole and parsed at once
        (``MAVLink.parse_buffer``); other transports go through ``recv_msg``, a message a
        call. The UDP path leaves out ``mavfile.post_message``, the connection's bookkeeping
        for MAVProxy-like tools (its last message of each type, sequence losses, parameter
        tables), which nothing here reads; and the calls that find nothing left after
        every message. The messages, their order and the signature checks are the same."""
        conn = self.conn
        if not isinstance(conn, mavutil.mavudp):
            while (msg := conn.recv_msg()) is not None:
                yield msg
            return
        parse = conn.mav.parse_buffer
        while datagram := conn.recv():  # b"" or "" when nothing is waiting
            yield from parse(datagram) or ()

    def poll(self) -> list[Any]:
        """Every message waiting now (non-blocking); autopilot heartbeats update mode/armed."""
        out = []
        messages = self._waiting()
        while True:
            try:
                msg = next(messages, None)
            except (OSError, ConnectionError):
                break
            if msg is None:
                break
            kind = msg.get_type()
            if kind == "BAD_DATA":
                self.bad_frames += 1
                continue
            if msg.get_srcSystem() != self.target:
                continue
            if kind == "HEARTBEAT" and msg.get_srcComponent() == MAV.MAV_COMP_ID_AUTOPILOT1:
                self.mode = msg.custom_mode
                self.armed = bool(msg.base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED)
                self.failsafe = msg.system_status == MAV.MAV_STATE_CRITICAL
            elif kind == "COMMAND_ACK" and msg.result == MAV.MAV_RESULT_ACCEPTED:
                # an accepted command takes effect now; heartbeats confirm it later
                if msg.command == MAV.MAV_CMD_DO_SET_MODE and self._pending_mode is not None:
                    self.mode = self._pending_mode
                    self.failsafe = False
                elif (
                    msg.command == MAV.MAV_CMD_COMPONENT_ARM_DISARM
                    and self._pending_arm is not None
                ):
                    self.armed = self._pending_arm
            out.append(msg)
        return out

    def heartbeat(self) -> None:
        """Our HEARTBEAT (about once a second), the signing clock brought up to date first."""
        advance_signing_clock(self.conn.mav)
        self.conn.mav.heartbeat_send(
            MAV.MAV_TYPE_ONBOARD_CONTROLLER, MAV.MAV_AUTOPILOT_INVALID, 0, 0, MAV.MAV_STATE_ACTIVE
        )

    def command(self, command: int, *params: float) -> None:
        p = [*params, *([0.0] * (7 - len(params)))]
        self.conn.mav.command_long_send(self.target, MAV.MAV_COMP_ID_AUTOPILOT1, command, 0, *p)

    def request_rate(self, message_id: int, rate_hz: float) -> None:
        self.command(MAV.MAV_CMD_SET_MESSAGE_INTERVAL, message_id, 1e6 / rate_hz)

    def stop_streams(self) -> None:
        """Stop every data stream (REQUEST_DATA_STREAM, MAV_DATA_STREAM_ALL, stop): the
        companion reads only what it asks for by SET_MESSAGE_INTERVAL and REQUEST_MESSAGE. In
        ArduPilot this zeroes the port's SRn_ rates (GCS_MAVLINK::handle_request_data_stream);
        HEARTBEAT and ODOMETRY are in no stream group and keep coming."""
        self.conn.mav.request_data_stream_send(
            self.target, MAV.MAV_COMP_ID_AUTOPILOT1, MAV.MAV_DATA_STREAM_ALL, 0, 0
        )

    def request_message(self, message_id: int) -> None:
        self.command(MAV.MAV_CMD_REQUEST_MESSAGE, message_id)

    def request_parameter(self, name: str) -> None:
        """PARAM_REQUEST_READ by name (index -1); the autopilot answers with PARAM_VALUE."""
        self.conn.mav.param_request_read_send(
            self.target, MAV.MAV_COMP_ID_AUTOPILOT1, name.encode("ascii"), -1
        )

    def set_mode(self, mode: RoverMode) -> None:
        self._pending_mode = int(mode)
        self.command(MAV.MAV_CMD_DO_SET_MODE, MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, int(mode))

    def arm(self, arm: bool) -> None:
        self._pending_arm = arm
        self.command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1.0 if arm else 0.0)

    def manual_control(
        self, throttle: float, steering: float, tag: int = NO_SAMPLE_TAG
    ) -> tuple[int, int]:
        """Throttle and steering in [-1, 1] (z and y axes); ``tag`` goes in aux1 (ignored by
        autopilots; ``latency_tag``, or ``NO_SAMPLE_TAG``). The (z, y) axes sent."""
        z, y = axis_from_unit(throttle), axis_from_unit(steering)
        self.conn.mav.manual_control_send(self.target, 0, y, z, 0, 0, 0, 0, 0, 0, tag)
        return z, y

    def close(self) -> None:
        self.conn.close()
