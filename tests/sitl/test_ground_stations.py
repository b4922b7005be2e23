"""MAVSDK (the PyPI mavsdk 4.x package, offline) against ``sitl run``, as a new user tries it.

Listens on the fleet GCS stream, as QGroundControl would: every vessel must show up with its
position, mode and armed state, and arm and mode commands must work.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import mavsdk
import pytest
from mavhelpers import SitlProcess, free_port_block, until
from mavsdk.plugins.action import Action
from mavsdk.plugins.info import Info
from mavsdk.plugins.mission_raw import MissionRaw
from mavsdk.plugins.param import Param, ParamError
from mavsdk.plugins.telemetry import FlightMode, Telemetry

import usvlink
from sitl.synthetic import line_fleet_toml
from usvlink.geodesy import Datum, ned_to_geodetic

#: networked runs paced by the wall clock
pytestmark = pytest.mark.realtime

VESSELS = 4


@pytest.fixture(scope="module")
def mavsdk_fleet(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    base = free_port_block(VESSELS + 1)
    gcs_port = base + VESSELS
    tmp = tmp_path_factory.mktemp("mavsdk")
    scenario = tmp / "line.toml"
    scenario.write_text(line_fleet_toml(VESSELS, base, f"127.0.0.1:{gcs_port}"))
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
    datum = Datum(63.4305, 10.3951)
    for sysid, tel in mavsdk_fleet["telemetry"].items():
        lat, lon = ned_to_geodetic(0.0, 20.0 * (sysid - 1), datum)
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
