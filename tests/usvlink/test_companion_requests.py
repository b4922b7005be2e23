"""What a companion asks its autopilot for, as the datagrams that leave its real link.

The companion's set-up requests (``Companion._ask``) go out on a real ``AutopilotLink`` to a
pymavlink connection that stands in for the autopilot's port. After each round the test sends a
marker (a parameter read by a name no round asks for) and reads up to it: UDP on loopback keeps
one socket's order, so what came before the marker is everything that round sent.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from itertools import count
from pathlib import Path
from typing import Any

import pytest
from mavhelpers import free_port_block
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from usvlink.bus.session import BusConfig, open_session
from usvlink.companion.loop import READBACK_SILENT_S, Companion
from usvlink.companion.readback import READBACK_RATE_HZ
from usvlink.mavlink.link import AutopilotLink
from usvlink.scenario import load_scenario

RATE_HZ = 200.0
_MAV = mavlink2.MAVLink(None, srcSystem=2, srcComponent=1)
_MARKS = count()


def _odometry(t_s: float) -> Any:
    return _MAV.odometry_encode(
        round(t_s * 1e6), mavlink2.MAV_FRAME_LOCAL_NED, mavlink2.MAV_FRAME_BODY_FRD,
        0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.3, 0.0, 0.0, 0.0, 0.0, 0.0,
        [math.nan] * 21, [math.nan] * 21, 0, 0, 100,
    )  # fmt: skip


def _rc_channels(boot_ms: int) -> Any:
    return _MAV.rc_channels_encode(boot_ms, 8, 1500, 1500, 1500, *([0] * 15), 255)


@pytest.fixture
def pair(case2_path: Path) -> Iterator[tuple[Companion, Any]]:
    """A follower's companion streaming at its control rate, and the port it sends to."""
    port = free_port_block(2)
    bus = BusConfig(mode="peer", connect=(), listen=(f"tcp/127.0.0.1:{port + 1}",))
    autopilot = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=2)
    try:
        with (
            AutopilotLink(f"udpout:127.0.0.1:{port}", 2, 191, 2) as link,
            open_session(bus) as session,
            Companion(load_scenario(case2_path), 1, link, session, "") as c,
        ):
            _answer_setup(c)
            for k in range(round(RATE_HZ)):  # a second of samples: the stream at its rate
                t = 1.0 + k / RATE_HZ
                c._on_odometry(_odometry(t), 1000.0 + t)
            _sent(c, autopilot)  # what the run's start asked for, before any round
            yield c, autopilot
    finally:
        autopilot.close()


def _answer_setup(c: Companion) -> None:
    """The origin and the UTC at boot, as the autopilot answers them."""
    c._on_origin(_MAV.gps_global_origin_encode(634305000, 103951000, 0))
    c._on_system_time(_MAV.system_time_encode(1_798_761_600_000_000, 0))


def _round(c: Companion, autopilot: Any, silent: bool = False) -> list[Any]:
    """One round of set-up requests: every message it sent, in order."""
    c._ask(silent)
    return _sent(c, autopilot)


def _sent(c: Companion, autopilot: Any) -> list[Any]:
    """Every message the companion sent since the last marker, in order."""
    mark = f"MARK{next(_MARKS)}"
    c.link.request_parameter(mark)
    sent: list[Any] = []
    while True:
        msg = autopilot.recv_match(blocking=True, timeout=5.0)
        assert msg is not None, f"the round's marker {mark} did not arrive within 5 s"
        if msg.get_type() == "PARAM_REQUEST_READ" and msg.param_id == mark:
            return sent
        sent.append(msg)


def _intervals(sent: list[Any]) -> dict[int, float]:
    """The SET_MESSAGE_INTERVAL requests among ``sent``: message id -> interval, us."""
    return {
        round(m.param1): m.param2
        for m in sent
        if m.get_type() == "COMMAND_LONG" and m.command == mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL
    }


RC = mavlink2.MAVLINK_MSG_ID_RC_CHANNELS
ODOMETRY = mavlink2.MAVLINK_MSG_ID_ODOMETRY


def test_rc_channels_is_asked_for_until_it_streams_and_again_when_it_stops(
    pair: tuple[Companion, Any],
) -> None:
    c, autopilot = pair
    # never heard: asked, at the read-back's rate; ODOMETRY streams at its rate and is not
    asked = _intervals(_round(c, autopilot))
    assert asked == {RC: pytest.approx(1e6 / READBACK_RATE_HZ)}
    c._on_rc_channels(_rc_channels(2000))
    assert c.readback_reports == 1
    assert _intervals(_round(c, autopilot)) == {}  # it streams: nothing asked
    # silent for longer than READBACK_SILENT_S (the report's arrival put that far back)
    assert c._readback_wall is not None
    c._readback_wall -= READBACK_SILENT_S + 0.1
    assert RC in _intervals(_round(c, autopilot))
    c._on_rc_channels(_rc_channels(2100))
    assert _intervals(_round(c, autopilot)) == {}


def test_a_restream_asks_for_rc_channels_with_odometry(pair: tuple[Companion, Any]) -> None:
    """Telemetry silent: the streams are stopped (which in ArduPilot ends RC_CHANNELS' stream
    group too) and asked for again, RC_CHANNELS with them, however lately it was heard."""
    c, autopilot = pair
    c._on_rc_channels(_rc_channels(2000))
    sent = _round(c, autopilot, silent=True)
    stops = [m for m in sent if m.get_type() == "REQUEST_DATA_STREAM"]
    assert len(stops) == 1 and stops[0].start_stop == 0
    stop_at = sent.index(stops[0])
    later = _intervals(sent[stop_at + 1 :])
    assert set(later) >= {ODOMETRY, RC}


def test_after_a_reboot_rc_channels_is_asked_for_again(pair: tuple[Companion, Any]) -> None:
    """The rebooted autopilot streams nothing it was asked for before: once its ODOMETRY
    streams at the rate again, RC_CHANNELS is still asked for, however lately it was heard."""
    c, autopilot = pair
    c._on_rc_channels(_rc_channels(2000))
    assert _intervals(_round(c, autopilot)) == {}
    c._on_odometry(_odometry(0.5), 1002.5)  # its clock starts again near zero
    assert c.clock_restarts == 1
    _answer_setup(c)  # the origin and the UTC asked for again
    for k in range(1, round(RATE_HZ) + 1):  # and it streams at the rate
        t = 0.5 + k / RATE_HZ
        c._on_odometry(_odometry(t), 1002.0 + t)
    assert c._sample_rate_hz() == pytest.approx(RATE_HZ)
    _sent(c, autopilot)  # what the restart asked for as the samples came
    assert _intervals(_round(c, autopilot)) == {RC: pytest.approx(1e6 / READBACK_RATE_HZ)}
