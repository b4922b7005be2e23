"""GUIDED, RTL and LOITER as ArduPilot Rover takes them (pure): DO_REPOSITION, position, velocity,
heading and turn-rate targets with Rover's type_mask rules, the 3 s lapse, home, and the
navigation that sails a vessel there (the kinematic loop closed here by hand)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import pytest

from sitl.autopilot.guided import (
    ACC_IGNORE,
    POS_IGNORE,
    VEL_IGNORE,
    YAW_IGNORE,
    YAW_RATE_IGNORE,
    Limits,
    NavTarget,
    Pose,
    steer,
)
from sitl.autopilot.mission import MissionItem
from sitl.autopilot.rcin import RC_INPUT_ON_ARRIVAL
from sitl.autopilot.vehicle import (
    CAPABILITIES,
    HOME_UNKNOWN,
    Ack,
    Action,
    Autopilot,
    AutopilotConfig,
    MissionSend,
    StatusText,
    StreamRequest,
)
from sitl.scenario import FLEET_PARAMETERS
from sitl.synthetic import GCS_ONLY_PARAMS
from usvlink.geodesy import Datum, ned_to_geodetic
from usvlink.mavlink.codec import MAV, DatagramParser, RoverMode, deg_e7

SYSID = 1
DATUM = Datum(63.4305, 10.3951)
HOME_NE = (2.0, -1.0)
LIMITS = Limits(1.0, 0.5, math.radians(20.0), 2.0, 0.5)


def _home() -> MissionItem:
    lat, lon = ned_to_geodetic(*HOME_NE, DATUM)
    return MissionItem(
        int(MAV.MAV_CMD_NAV_WAYPOINT), int(MAV.MAV_FRAME_GLOBAL), deg_e7(lat), deg_e7(lon)
    )


CONFIG = AutopilotConfig(
    sysid=SYSID,
    max_surge_force_n=500.0,
    max_yaw_moment_nm=100.0,
    has_path=False,
    params=tuple(
        {**FLEET_PARAMETERS, **GCS_ONLY_PARAMS, "WP_SPEED": 0.5, "ATC_STR_RAT_MAX": 20.0}.items()
    ),
    home=_home(),
    rc_input=RC_INPUT_ON_ARRIVAL,  # the setpoints' reading is tested in test_vehicle.py
    datum=DATUM,
)


def frame(build: Callable[[Any], Any]) -> Any:
    mav = MAV.MAVLink(None, srcSystem=255, srcComponent=190)
    (msg,) = DatagramParser().parse(build(mav).pack(mav))
    return msg


def command(cmd: int, *params: float) -> Any:
    p = [*params, *([0.0] * (7 - len(params)))]
    return frame(lambda m: m.command_long_encode(SYSID, 1, cmd, 0, *p))


def command_int(cmd: int, p1: float, p2: float, lat: float, lon: float) -> Any:
    x, y = deg_e7(lat), deg_e7(lon)
    return frame(
        lambda m: m.command_int_encode(
            SYSID, 1, MAV.MAV_FRAME_GLOBAL_INT, cmd, 0, 0, p1, p2, 0, 0, x, y, 0.0
        )
    )


def guided(ap: Autopilot, t_s: float = 0.0) -> None:
    ap.handle(command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1), t_s)
    ap.handle(command(MAV.MAV_CMD_DO_SET_MODE, 1, RoverMode.GUIDED), t_s)
    assert ap.mode == RoverMode.GUIDED and ap.navigates


def local_target(mask: int, *, x: float = 0.0, y: float = 0.0, vx: float = 0.0, vy: float = 0.0,
                 yaw: float = 0.0, yaw_rate: float = 0.0,
                 frame_id: int = int(MAV.MAV_FRAME_LOCAL_NED)) -> Any:  # fmt: skip
    return frame(
        lambda m: m.set_position_target_local_ned_encode(
            0, SYSID, 1, frame_id, mask, x, y, 0, vx, vy, 0, 0, 0, 0, yaw, yaw_rate
        )
    )


def sail(ap: Autopilot, t0: float, seconds: float, dt: float = 0.1) -> list[Action]:
    """Close the kinematic loop: the vessel sails what navigation asks, ``dt`` at a time."""
    said: list[Action] = []
    t = t0
    while t < t0 + seconds:
        speed, rate, actions = ap.navigate(t)
        said.extend(actions)
        n, e, psi = ap.pose
        ap.pose = Pose(
            n + speed * math.cos(psi) * dt, e + speed * math.sin(psi) * dt, psi + rate * dt
        )
        t += dt
    return said


def test_the_capabilities_name_what_rover_offers() -> None:
    for bit in ("SET_POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_GLOBAL_INT",
                "SET_ATTITUDE_TARGET", "MISSION_INT", "COMMAND_INT"):  # fmt: skip
        assert CAPABILITIES & getattr(MAV, f"MAV_PROTOCOL_CAPABILITY_{bit}"), bit


def test_guided_starts_loitering_and_a_reposition_sails_there_then_reports_it() -> None:
    ap = Autopilot(CONFIG)
    ap.pose = Pose(0.0, 0.0, 0.0)
    guided(ap)
    assert ap.nav.kind == "loiter"
    lat, lon = ned_to_geodetic(8.0, 6.0, DATUM)
    out = ap.handle(command_int(MAV.MAV_CMD_DO_REPOSITION, -1, 0, lat, lon), 1.0)
    assert out == [Ack(MAV.MAV_CMD_DO_REPOSITION, MAV.MAV_RESULT_ACCEPTED, 255, 190)]
    assert ap.nav.kind == "wp" and math.isclose(ap.nav.speed_mps, 0.5)
    said = sail(ap, 1.0, 60.0)
    reached = [a for a in said if isinstance(a, MissionSend) and a.send.kind == "reached"]
    assert len(reached) == 1 and reached[0].send.seq == 0  # Rover reports item 0 in GUIDED
    assert math.dist(ap.pose[:2], (8.0, 6.0)) <= LIMITS.wp_radius_m + 0.05
    assert ap.nav.kind == "loiter"  # a boat holds station where it arrived


def test_a_reposition_with_the_change_mode_flag_enters_guided_from_hold() -> None:
    ap = Autopilot(CONFIG)
    ap.handle(command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1), 0.0)
    lat, lon = ned_to_geodetic(5.0, 0.0, DATUM)
    (ack, text) = ap.handle(command_int(MAV.MAV_CMD_DO_REPOSITION, 0.25, 1, lat, lon), 0.0)
    assert ack.result == MAV.MAV_RESULT_ACCEPTED  # type: ignore[union-attr]
    assert text == StatusText(MAV.MAV_SEVERITY_INFO, "Mode GUIDED")
    assert ap.mode == RoverMode.GUIDED and ap.nav.speed_mps == 0.25
    # as a COMMAND_LONG, latitude and longitude in params 5 and 6 (degrees)
    lat, lon = ned_to_geodetic(0.0, 5.0, DATUM)
    (ack,) = ap.handle(command(MAV.MAV_CMD_DO_REPOSITION, -1, 0, 0, 0, lat, lon), 0.0)
    assert ack.result == MAV.MAV_RESULT_ACCEPTED  # type: ignore[union-attr]
    assert math.isclose(ap.nav.east_m, 5.0, abs_tol=0.02) and abs(ap.nav.north_m) < 0.02
    (ack,) = ap.handle(command_int(MAV.MAV_CMD_DO_REPOSITION, -1, 0, 0.0, 0.0), 0.0)
    assert ack.result == MAV.MAV_RESULT_DENIED  # type: ignore[union-attr]


def test_position_targets_follow_the_frame_rover_reads() -> None:
    ap = Autopilot(CONFIG)
    ap.pose = Pose(10.0, 10.0, math.pi / 2)  # heading east
    guided(ap)
    only_pos = VEL_IGNORE | ACC_IGNORE | YAW_IGNORE | YAW_RATE_IGNORE
    ap.handle(local_target(only_pos, x=3.0, y=4.0), 0.0)
    assert (ap.nav.kind, ap.nav.north_m, ap.nav.east_m) == ("wp", 3.0, 4.0)  # about the origin
    ap.handle(local_target(only_pos, x=3.0, y=4.0, frame_id=MAV.MAV_FRAME_LOCAL_OFFSET_NED), 0.0)
    assert (ap.nav.north_m, ap.nav.east_m) == (13.0, 14.0)  # about the vessel
    ap.handle(local_target(only_pos, x=2.0, frame_id=MAV.MAV_FRAME_BODY_OFFSET_NED), 0.0)
    assert math.isclose(ap.nav.north_m, 10.0, abs_tol=1e-9) and math.isclose(ap.nav.east_m, 12.0)
    lat, lon = ned_to_geodetic(-4.0, 7.0, DATUM)
    ap.handle(
        frame(
            lambda m: m.set_position_target_global_int_encode(
                0,
                SYSID,
                1,
                MAV.MAV_FRAME_GLOBAL_INT,
                only_pos,
                deg_e7(lat),
                deg_e7(lon),
                0,
                0,
                0,
                0,
                0,
                0,
                0,
                0,
                0,
            )
        ),
        0.0,
    )
    assert math.dist((ap.nav.north_m, ap.nav.east_m), (-4.0, 7.0)) < 0.02
    # acceleration not ignored: refused with Rover's text
    out = ap.handle(local_target(VEL_IGNORE | YAW_IGNORE | YAW_RATE_IGNORE, x=1.0), 0.0)
    assert out == [
        StatusText(
            MAV.MAV_SEVERITY_INFO, "Ignoring SET_POSITION_TARGET_LOCAL_NED; set ACC_IGNORE in mask"
        )
    ]
    assert ap.nav.north_m != 1.0


def test_velocity_yaw_and_yaw_rate_masks_pick_rovers_submodes() -> None:
    ap = Autopilot(CONFIG)
    guided(ap)
    base = POS_IGNORE | ACC_IGNORE
    ap.handle(local_target(base | YAW_IGNORE | YAW_RATE_IGNORE, vx=0.0, vy=0.375), 1.0)
    assert ap.nav == NavTarget("heading", speed_mps=0.375, yaw_rad=math.pi / 2, set_s=1.0)
    ap.handle(local_target(base | YAW_IGNORE, vx=-0.25, yaw_rate=0.125), 2.0)
    assert ap.nav == NavTarget("turn_rate", speed_mps=-0.25, yaw_rate_radps=0.125, set_s=2.0)
    ap.handle(local_target(base | YAW_RATE_IGNORE, vx=5.0, yaw=1.0), 3.0)  # speed capped
    assert ap.nav == NavTarget("heading", speed_mps=0.5, yaw_rad=1.0, set_s=3.0)
    ap.handle(local_target(POS_IGNORE | VEL_IGNORE | ACC_IGNORE | YAW_RATE_IGNORE, yaw=-1.0), 4.0)
    assert ap.nav == NavTarget("heading", yaw_rad=-1.0, set_s=4.0)
    assert ap.counters["guided_targets"] == 4
    # SET_ATTITUDE_TARGET: thrust is a fraction of WP_SPEED, the yaw rate unless ignored
    ap.handle(
        frame(
            lambda m: m.set_attitude_target_encode(
                0, SYSID, 1, 0b0000_0011, [1, 0, 0, 0], 0, 0, 0.125, 0.5
            )
        ),
        5.0,
    )
    assert ap.nav == NavTarget("turn_rate", speed_mps=0.25, yaw_rate_radps=0.125, set_s=5.0)


def test_a_heading_target_lapses_after_three_seconds_into_a_loiter() -> None:
    ap = Autopilot(CONFIG)
    guided(ap)
    ap.handle(local_target(POS_IGNORE | ACC_IGNORE | YAW_IGNORE | YAW_RATE_IGNORE, vx=0.4), 10.0)
    said = sail(ap, 10.0, 2.9)
    assert not said and ap.nav.kind == "heading" and ap.pose.north_m > 1.0
    said = sail(ap, 12.9, 0.3)
    assert said == [
        StatusText(MAV.MAV_SEVERITY_WARNING, "target not received last 3secs, stopping")
    ]
    assert ap.nav.kind == "loiter" and ap.counters["guided_targets_lapsed"] == 1


def test_targets_outside_guided_are_dropped_and_counted() -> None:
    ap = Autopilot(CONFIG)
    ap.handle(command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1), 0.0)
    out = ap.handle(
        local_target(VEL_IGNORE | ACC_IGNORE | YAW_IGNORE | YAW_RATE_IGNORE, x=5.0), 0.0
    )
    assert out == [] and ap.counters["dropped_target_not_guided"] == 1 and ap.nav.kind == "stop"


def test_rtl_sails_home_says_so_and_loiters_there() -> None:
    ap = Autopilot(CONFIG)
    ap.pose = Pose(-6.0, 5.0, 0.0)
    ap.handle(command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1), 0.0)
    (ack, text) = ap.handle(command(MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH), 0.0)
    assert ack.result == MAV.MAV_RESULT_ACCEPTED and ap.mode == RoverMode.RTL  # type: ignore[union-attr]
    assert text == StatusText(MAV.MAV_SEVERITY_INFO, "Mode RTL")
    said = sail(ap, 0.0, 80.0)
    assert StatusText(MAV.MAV_SEVERITY_INFO, "Reached destination") in said
    assert math.dist(ap.pose[:2], HOME_NE) <= LIMITS.wp_radius_m + 0.05
    assert ap.nav.kind == "loiter"
    # without a home there is no RTL
    homeless = Autopilot(dataclasses.replace(CONFIG, home=HOME_UNKNOWN))
    (ack,) = homeless.handle(command(MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH), 0.0)
    assert ack.result == MAV.MAV_RESULT_FAILED  # type: ignore[union-attr]


def test_the_failsafe_action_rtl_takes_the_vessel_home() -> None:
    ap = Autopilot(dataclasses.replace(CONFIG, params=(*CONFIG.params, ("FS_ACTION", 1.0))))
    ap.handle(command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1), 0.0)
    ap.handle(command(MAV.MAV_CMD_DO_SET_MODE, 1, RoverMode.MANUAL), 0.0)
    ap.handle(frame(lambda m: m.heartbeat_encode(6, 8, 0, 0, 0)), 0.0)  # a GCS once seen
    ap.update(10.0)  # the GCS silent since 0 s: the condition starts
    out = ap.update(12.0)  # and outlasts FS_TIMEOUT
    assert StatusText(MAV.MAV_SEVERITY_WARNING, "GCS Failsafe") in out
    assert ap.mode == RoverMode.RTL and ap.navigates


def test_loiter_holds_station_with_rovers_radius() -> None:
    target = NavTarget("loiter", 0.0, 0.0)
    assert steer(target, Pose(1.5, 0.0, 0.0), 0.0, LIMITS)[:2] == (0.0, 0.0)  # inside: drift
    speed, rate, *_ = steer(target, Pose(4.0, 0.0, 0.0), 0.0, LIMITS)
    assert math.isclose(speed, 0.5)  # 0.5 per metre, 2 m beyond the radius: capped at WP_SPEED
    assert rate != 0.0  # turning back toward the point
    speed, *_ = steer(target, Pose(2.4, 0.0, math.pi), 0.0, LIMITS)
    assert math.isclose(speed, 0.5 * 0.4)


def test_loiter_mode_brings_a_drifted_boat_back() -> None:
    ap = Autopilot(CONFIG)
    ap.pose = Pose(0.0, 0.0, 0.0)
    ap.handle(command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1), 0.0)
    ap.handle(command(MAV.MAV_CMD_DO_SET_MODE, 1, RoverMode.LOITER), 0.0)
    assert ap.mode == RoverMode.LOITER and ap.navigates
    ap.pose = Pose(6.0, 0.0, 0.0)  # pushed away
    sail(ap, 0.0, 60.0)
    assert math.hypot(*ap.pose[:2]) <= 2.0 + 0.05


def test_guided_points_from_mission_items_with_current_2() -> None:
    ap = Autopilot(CONFIG)
    guided(ap)
    lat, lon = ned_to_geodetic(3.0, 3.0, DATUM)
    out = ap.handle(
        frame(
            lambda m: m.mission_item_int_encode(
                SYSID,
                1,
                0,
                MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                MAV.MAV_CMD_NAV_WAYPOINT,
                2,
                1,
                0,
                0,
                0,
                0,
                deg_e7(lat),
                deg_e7(lon),
                0,
            )
        ),
        0.0,
    )
    assert [a.send.value for a in out if isinstance(a, MissionSend)] == [MAV.MAV_MISSION_ACCEPTED]
    assert math.dist((ap.nav.north_m, ap.nav.east_m), (3.0, 3.0)) < 0.02
    assert ap.mission.count == 1  # the mission itself untouched


def test_stream_and_throttle_parameters_take_effect_at_once() -> None:
    ap = Autopilot(CONFIG)
    set_sr = frame(lambda m: m.param_set_encode(SYSID, 1, b"SR1_POSITION", 2.0, 9))
    value, request = ap.handle(set_sr, 0.0)
    assert value.value == 2.0  # type: ignore[union-attr]
    assert request == StreamRequest(int(MAV.MAV_DATA_STREAM_POSITION), 2.0, True, "gcs")
    ap.handle(command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1), 0.0)
    ap.handle(command(MAV.MAV_CMD_DO_SET_MODE, 1, RoverMode.MANUAL), 0.0)
    ap.handle(frame(lambda m: m.manual_control_encode(SYSID, 0, 0, 1000, 0, 0)), 0.0)
    assert ap.actuator_commands()[0] == 500.0  # full throttle
    ap.handle(frame(lambda m: m.param_set_encode(SYSID, 1, b"MOT_THR_MAX", 40, 6)), 0.0)
    assert ap.actuator_commands()[0] == pytest.approx(200.0)  # AP_MotorsUGV's limit: 40 %


def test_auto_sails_its_route_leg_by_leg_and_stops_after_the_last() -> None:
    """The same navigation in AUTO: MISSION_ITEM_REACHED 1, 2, 3 in order, each within
    WP_RADIUS (or past it along its leg), then stopped in place."""
    points = [(6.0, 0.0), (10.0, 3.0), (14.0, 3.0)]

    def item(n: float, e: float) -> MissionItem:
        lat, lon = ned_to_geodetic(n, e, DATUM)
        frame_id = int(MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT)
        return MissionItem(int(MAV.MAV_CMD_NAV_WAYPOINT), frame_id, deg_e7(lat), deg_e7(lon))

    ap = Autopilot(dataclasses.replace(CONFIG, route=tuple(item(*p) for p in points)))
    ap.pose = Pose(0.0, 0.0, 0.0)
    ap.handle(command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1), 0.0)
    ap.handle(command(MAV.MAV_CMD_MISSION_START), 0.0)
    assert ap.mode == RoverMode.AUTO and ap.navigates
    said = sail(ap, 0.0, 120.0)
    reached = [a.send.seq for a in said if isinstance(a, MissionSend) and a.send.kind == "reached"]
    assert reached == [1, 2, 3] and ap.counters["waypoints_reached"] == 3
    assert math.dist(ap.pose[:2], points[-1]) <= LIMITS.wp_radius_m + 0.05
    assert ap.navigate(200.0)[:2] == (0.0, 0.0)  # done: hold in place
