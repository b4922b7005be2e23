"""The mission protocol (pure, as ArduPilot's MissionItemProtocol_Waypoints answers it) and the
LOS guidance a leader sails its waypoints with."""

from __future__ import annotations

import math

import pytest

from sitl.autopilot.mission import (
    REQUEST_RETRY_S,
    UPLOAD_TIMEOUT_S,
    MissionItem,
    MissionStore,
    Send,
)
from sitl.guidance import Leg, leg_errors, los_command, reached
from usvlink.mavlink.codec import MAV

GCS = (255, 190)
HOME = MissionItem(int(MAV.MAV_CMD_NAV_WAYPOINT), int(MAV.MAV_FRAME_GLOBAL), 634305000, 103951000)


def waypoint(k: int, frame: int = int(MAV.MAV_FRAME_GLOBAL_INT)) -> MissionItem:
    return MissionItem(int(MAV.MAV_CMD_NAV_WAYPOINT), frame, 634305000 + 100 * k, 103951000)


def upload(store: MissionStore, items: list[MissionItem], t_s: float = 0.0) -> list[Send]:
    """A GCS's upload: count, then each item the vehicle asks for; the vehicle's last reply."""
    out = store.on_count(GCS, len(items), 0, t_s)
    while out and out[-1].kind == "request":
        seq = out[-1].seq
        out = store.on_item(GCS, seq, 0, items[seq], t_s)
    return out


def test_upload_then_download_gives_the_route_back_with_home_first() -> None:
    store = MissionStore(HOME)
    route = [waypoint(0), waypoint(1), waypoint(2), waypoint(3), waypoint(4)]
    assert upload(store, route) == [Send("ack", GCS, value=int(MAV.MAV_MISSION_ACCEPTED))]
    assert store.count == 5 and store.has_route() and store.current == 1
    assert store.on_request_list(GCS, 0) == [Send("count", GCS, value=5)]
    got = [store.on_request(GCS, k, 0, legacy=False)[0] for k in range(5)]
    assert got[0].item == HOME  # item 0 is the vehicle's home, not the uploaded one
    assert [g.item for g in got[1:]] == route[1:]
    assert store.on_request(GCS, 1, 0, legacy=True)[0].kind == "item_legacy"
    (bad,) = store.on_request(GCS, 9, 0, legacy=False)
    assert bad == Send("ack", GCS, value=int(MAV.MAV_MISSION_INVALID_SEQUENCE))


def test_an_upload_replaces_the_mission_only_when_complete() -> None:
    store = MissionStore(HOME)
    upload(store, [waypoint(0), waypoint(1), waypoint(2)])
    version = store.version
    out = store.on_count(GCS, 4, 0, 10.0)
    assert out == [Send("request", GCS, seq=0)]
    store.on_item(GCS, 0, 0, waypoint(0), 10.1)
    assert store.count == 3 and store.version == version  # the old route still sails
    assert store.update(10.1 + REQUEST_RETRY_S + 0.01) == [Send("request", GCS, seq=1)]  # again
    (gone,) = store.update(10.1 + UPLOAD_TIMEOUT_S + 0.01)
    assert gone == Send("ack", GCS, value=int(MAV.MAV_MISSION_OPERATION_CANCELLED))
    assert store.count == 3


def test_what_an_upload_may_not_do() -> None:
    store = MissionStore(HOME)
    assert store.on_count(GCS, 3, int(MAV.MAV_MISSION_TYPE_FENCE), 0.0)[0].value == int(
        MAV.MAV_MISSION_UNSUPPORTED
    )
    store.on_count(GCS, 3, 0, 0.0)
    assert store.on_item((1, 1), 0, 0, waypoint(0), 0.0) == []  # not the uploader
    skipped = store.on_item(GCS, 2, 0, waypoint(2), 0.0)
    assert skipped[0].value == int(MAV.MAV_MISSION_INVALID_SEQUENCE)
    store.on_item(GCS, 0, 0, waypoint(0), 0.0)
    local = waypoint(1, frame=int(MAV.MAV_FRAME_LOCAL_NED))
    assert store.on_item(GCS, 1, 0, local, 0.0)[0].value == int(MAV.MAV_MISSION_UNSUPPORTED_FRAME)
    assert not store.has_route()


def test_clear_set_current_and_advance() -> None:
    store = MissionStore(HOME)
    upload(store, [waypoint(0), waypoint(1), waypoint(2)])
    assert store.on_set_current(GCS, 2) == [Send("current", GCS, seq=2, value=3)]
    assert store.advance() == 2 and store.advance() is None  # the last one reached
    assert store.on_clear(GCS, 0)[0].value == int(MAV.MAV_MISSION_ACCEPTED)
    assert store.count == 1 and not store.has_route()


def test_leg_errors_and_reaching() -> None:
    leg = Leg(0.0, 0.0, 10.0, 0.0)  # due north
    chi, cross, to_go = leg_errors(leg, 4.0, 1.0)
    assert (chi, cross, to_go) == pytest.approx((0.0, 1.0, 6.0))  # 1 m to starboard (east)
    assert not reached(leg, 8.5, 0.0, 1.0)
    assert reached(leg, 9.2, 0.5, 1.0)  # within the radius
    assert reached(leg, 10.5, 3.0, 1.0)  # past it along the leg


def test_los_steers_back_onto_the_leg_and_respects_the_turn_limit() -> None:
    leg = Leg(0.0, 0.0, 10.0, 0.0)
    u, r = los_command(leg, 2.0, 1.0, 0.0, 0.2, 3.0, 0.5, 1.0)
    assert u == 0.2 and r < 0.0  # starboard of the leg: turn to port
    assert r == pytest.approx(0.5 * -math.atan2(1.0, 3.0))
    _, r = los_command(leg, 2.0, -30.0, 0.0, 0.2, 3.0, 0.5, math.radians(6.0))
    assert r == pytest.approx(math.radians(6.0))  # limited


def test_a_kinematic_leader_on_los_reaches_every_waypoint() -> None:
    """The guidance closed around a unicycle at 0.2 m/s and 6 deg/s: a square's corners."""
    corners = [(10.0, 0.0), (10.0, 10.0), (0.0, 10.0), (0.0, 0.0)]
    x, y, psi, dt = 0.0, 0.0, 0.0, 0.05
    start, k, visited = (0.0, 0.0), 0, []
    for _ in range(int(600 / dt)):
        leg = Leg(*start, *corners[k])
        if reached(leg, x, y, 1.0):
            visited.append(k)
            start, k = corners[k], k + 1
            if k == len(corners):
                break
            continue
        u, r = los_command(leg, x, y, psi, 0.2, 3.0, 0.5, math.radians(6.0))
        x += u * math.cos(psi) * dt
        y += u * math.sin(psi) * dt
        psi += r * dt
    assert visited == [0, 1, 2, 3]


def test_the_autopilot_takes_an_upload_and_sails_it_in_auto() -> None:
    """Real MAVLink 2 frames through ``Autopilot.handle``: AUTO is denied until a mission is
    there; after the upload the vehicle follows its route and reports each waypoint."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink2

    from sitl.autopilot.vehicle import Autopilot, AutopilotConfig, MissionSend
    from usvlink.mavlink.codec import DatagramParser, RoverMode

    mav = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)

    def arrive(msg: object) -> object:
        (parsed,) = DatagramParser().parse(msg.pack(mav))  # type: ignore[attr-defined]
        return parsed

    ap = Autopilot(AutopilotConfig(1, 500.0, 500.0, has_path=False, home=HOME))
    set_auto = arrive(
        mav.command_long_encode(1, 1, MAV.MAV_CMD_DO_SET_MODE, 0, 1, 10, 0, 0, 0, 0, 0)
    )
    assert ap.handle(set_auto, 0.0)[0].result == MAV.MAV_RESULT_DENIED  # type: ignore[union-attr]
    out = ap.handle(arrive(mav.mission_count_encode(1, 1, 3, 0)), 0.0)
    for seq in range(3):
        assert out == [MissionSend(Send("request", GCS, seq=seq))]
        item = waypoint(seq)
        fields = (item.frame, item.command, 0, 1, 0, 0, 0, 0, item.lat_e7, item.lon_e7, 0.0, 0)
        out = ap.handle(arrive(mav.mission_item_int_encode(1, 1, seq, *fields)), 0.1)
    assert out == [MissionSend(Send("ack", GCS, value=int(MAV.MAV_MISSION_ACCEPTED)))]
    arm = arrive(
        mav.command_long_encode(1, 1, MAV.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    )
    ap.handle(arm, 0.2)
    assert ap.handle(set_auto, 0.2)[0].result == MAV.MAV_RESULT_ACCEPTED  # type: ignore[union-attr]
    assert ap.mode == RoverMode.AUTO and ap.follows_route and not ap.follows_path
    (reached_1,) = ap.waypoint_reached()
    assert reached_1 == MissionSend(Send("reached", (0, 0), seq=1), everyone=True)
    assert ap.mission.current == 2
    fence = arrive(mav.mission_count_encode(1, 1, 2, int(MAV.MAV_MISSION_TYPE_FENCE)))
    (refused,) = ap.handle(fence, 1.0)
    assert refused == MissionSend(Send("ack", GCS, value=int(MAV.MAV_MISSION_UNSUPPORTED)))
