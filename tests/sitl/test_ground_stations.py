"""MAVSDK (the PyPI mavsdk 4.x package, offline) against ``sitl run``, as a new user tries it.

Listens on the fleet GCS stream, as QGroundControl would: every vessel must show up with its
position, mode and armed state; arming, modes, parameters, AUTOPILOT_VERSION, mission upload and
download, ``goto_location`` (DO_REPOSITION into GUIDED) and ``return_to_launch`` must work. Each
test drives its own vessel, so they pass in any order.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Any

import mavsdk
import pytest
from mavhelpers import SitlProcess, free_port_block, until
from mavsdk.plugins.action import Action
from mavsdk.plugins.info import Info
from mavsdk.plugins.mission_raw import MissionItem, MissionRaw
from mavsdk.plugins.param import Param, ParamError
from mavsdk.plugins.telemetry import FlightMode, Telemetry

import usvlink
from sitl.synthetic import GCS_ONLY_PARAMS, line_fleet_toml
from usvlink.geodesy import Datum, geodetic_to_ned, ned_to_geodetic

#: networked runs paced by the wall clock
pytestmark = pytest.mark.realtime

VESSELS = 6
DATUM = Datum(63.4305, 10.3951)  # line_fleet_toml's
#: vessels no test moves or arms
UNTOUCHED = (2, 3, 4)
#: WP_SPEED for GUIDED and RTL here, turning at up to 60 deg/s (the fleet's file sails its
#: leader at 0.2 m/s turning at 6 deg/s)
SPEED_MPS = 1.0


def start_of(sysid: int) -> tuple[float, float]:
    """Where vessel ``sysid`` starts, north and east metres (20 m apart along east)."""
    return 0.0, 20.0 * (sysid - 1)


def distance_m(tel: Telemetry, north_m: float, east_m: float) -> float:
    pos = tel.position()
    n, e = geodetic_to_ned(pos.latitude_deg, pos.longitude_deg, DATUM)
    return math.hypot(n - north_m, e - east_m)


@pytest.fixture(scope="module")
def mavsdk_fleet(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    base = free_port_block(VESSELS + 1)
    gcs_port = base + VESSELS
    tmp = tmp_path_factory.mktemp("mavsdk")
    scenario = tmp / "line.toml"
    scenario.write_text(
        line_fleet_toml(
            VESSELS,
            base,
            f"127.0.0.1:{gcs_port}",
            params={**GCS_ONLY_PARAMS, "WP_SPEED": SPEED_MPS, "ATC_STR_RAT_MAX": 60.0},
        )
    )
    sim = SitlProcess(scenario, tmp / "run")
    cfg = mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.GROUND_STATION)
    drone = mavsdk.Mavsdk(cfg)
    try:
        assert drone.add_any_connection(f"udpin://127.0.0.1:{gcs_port}") == 0
        until(lambda: drone.system_count() == VESSELS, 90.0, "every vessel discovered")
        systems = {s.get_system_id(): s for s in drone.get_systems()}
        yield {"systems": systems, "telemetry": {k: Telemetry(s) for k, s in systems.items()}}
    finally:
        drone.destroy()
        rc, _, _, err = sim.stop()
        assert rc == 0, err


def test_every_vessel_with_position_mode_and_armed_state(mavsdk_fleet: dict[str, Any]) -> None:
    assert sorted(mavsdk_fleet["systems"]) == list(range(1, VESSELS + 1))
    for sysid in (1, *UNTOUCHED):
        tel = mavsdk_fleet["telemetry"][sysid]
        lat, lon = ned_to_geodetic(*start_of(sysid), DATUM)
        until(
            lambda tel=tel: tel.position().latitude_deg == tel.position().latitude_deg,
            5.0,
            "position",
        )
        pos = tel.position()
        assert pos.longitude_deg == pytest.approx(lon, abs=1e-6)
        if sysid == 1:  # the leader may have sailed its path north already (the other test)
            assert pos.latitude_deg >= lat - 1e-6
        else:
            assert pos.latitude_deg == pytest.approx(lat, abs=1e-6)
        if sysid in UNTOUCHED:
            until(lambda tel=tel: tel.flight_mode() == FlightMode.HOLD, 5.0, "HOLD")
            until(lambda tel=tel: tel.armed() is False, 5.0, "disarmed")


def test_arm_disarm_and_mode_changes(mavsdk_fleet: dict[str, Any]) -> None:
    leader = mavsdk_fleet["systems"][1]
    tel = mavsdk_fleet["telemetry"][1]
    action = Action(leader)
    action.arm()
    until(lambda: tel.armed() is True, 5.0, "armed")
    MissionRaw(leader).start_mission()  # the leader's path: AUTO
    until(lambda: tel.flight_mode() == FlightMode.MISSION, 5.0, "AUTO")
    start = tel.position().latitude_deg
    until(lambda: tel.position().latitude_deg > start + 1e-6, 5.0, "moving along the path")
    action.hold()
    until(lambda: tel.flight_mode() == FlightMode.HOLD, 5.0, "HOLD")
    action.disarm()
    until(lambda: tel.armed() is False, 5.0, "disarmed")
    # another vessel is untouched
    assert mavsdk_fleet["telemetry"][2].armed() is False


def test_parameters_set_and_read_back(mavsdk_fleet: dict[str, Any]) -> None:
    """MAVSDK's parameter plugin: PARAM_SET answered with PARAM_VALUE, the value kept."""
    param = Param(mavsdk_fleet["systems"][3])
    param.set_param_float("FS_TIMEOUT", 2.0)
    assert param.get_param_float("FS_TIMEOUT") == pytest.approx(2.0)
    assert param.get_param_int("FRAME_CLASS") == 2  # an integer parameter, typed INT32
    with pytest.raises(ParamError):
        param.set_param_float("FS_TIMEOUT", 500.0)  # outside [1, 100]: the value is kept
    assert param.get_param_float("FS_TIMEOUT") == pytest.approx(2.0)


def test_autopilot_version_is_read(mavsdk_fleet: dict[str, Any]) -> None:
    """MAVSDK asks for AUTOPILOT_VERSION when it discovers a system; Info has it."""
    info = Info(mavsdk_fleet["systems"][4])
    version = info.get_version()
    packed = (version.flight_sw_major, version.flight_sw_minor, version.flight_sw_patch)
    assert packed == tuple(int(p) for p in usvlink.__version__.split("."))  # this package's


def test_goto_location_then_return_to_launch(mavsdk_fleet: dict[str, Any]) -> None:
    """``goto_location`` (DO_REPOSITION, into GUIDED) sails the vessel there and it holds
    station; ``return_to_launch`` (RTL) brings it home."""
    sysid = 5
    vessel = mavsdk_fleet["systems"][sysid]
    tel = mavsdk_fleet["telemetry"][sysid]
    action = Action(vessel)
    action.arm()
    until(lambda: tel.armed() is True, 5.0, "armed")
    home = start_of(sysid)
    target = (home[0] + 5.0, home[1] + 3.0)
    lat, lon = ned_to_geodetic(*target, DATUM)
    action.goto_location(lat, lon, 0.0, 0.0)
    until(lambda: distance_m(tel, *target) < 1.2, 30.0, "at the goto location")
    action.return_to_launch()
    until(lambda: tel.flight_mode() == FlightMode.RETURN_TO_LAUNCH, 5.0, "RTL")
    until(lambda: distance_m(tel, *home) < 1.2, 30.0, "back home")
    action.disarm()


def test_a_mission_uploaded_is_downloaded_with_the_vessels_home(
    mavsdk_fleet: dict[str, Any],
) -> None:
    sysid = 6
    raw = MissionRaw(mavsdk_fleet["systems"][sysid])
    north, east = start_of(sysid)
    items = []
    for seq, (dn, de) in enumerate([(0.0, 0.0), (10.0, 0.0), (10.0, 10.0)]):
        lat, lon = ned_to_geodetic(north + dn, east + de, DATUM)
        items.append(
            MissionItem(
                seq,
                3,
                16,
                int(seq == 0),
                1,
                0.0,
                0.0,
                0.0,
                0.0,
                round(lat * 1e7),
                round(lon * 1e7),
                0.0,
                0,
            )
        )
    raw.upload_mission(items)
    got = raw.download_mission()
    assert [it.seq for it in got] == [0, 1, 2]
    assert [(it.x, it.y) for it in got[1:]] == [(it.x, it.y) for it in items[1:]]
    assert [it.command for it in got] == [16, 16, 16]
    home_lat, home_lon = ned_to_geodetic(north, east, DATUM)  # item 0: the vessel's own home
    assert got[0].x == round(home_lat * 1e7) and got[0].y == round(home_lon * 1e7)
