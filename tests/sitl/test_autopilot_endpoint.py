"""The simulated autopilots over real UDP sockets, driven with pymavlink as a GCS would."""

from __future__ import annotations

import json
import math
import os
import signal
import socket
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from mavhelpers import (
    FAST_RATES,
    SitlProcess,
    arm_manual,
    command,
    connect,
    drain,
    free_port_block,
    heartbeat_from,
    odometry,
    wait_for,
)
from pymavlink import mavutil

from sitl.autopilot.params import SPECS
from sitl.synthetic import GCS_ONLY_PARAMS, line_fleet_toml
from usvlink.mavlink.ardupilot import axis_to_pwm

#: networked runs paced by the wall clock
pytestmark = pytest.mark.realtime

MAV = mavutil.mavlink
RATES = FAST_RATES
VESSELS = 12  # each test drives a vessel of its own (a test may run first or last)


@pytest.fixture(scope="module")
def fleet(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    base = free_port_block(VESSELS + 1)
    gcs_port = base + VESSELS
    tmp = tmp_path_factory.mktemp("sitl")
    scenario = tmp / "line.toml"
    scenario.write_text(
        line_fleet_toml(VESSELS, base, f"127.0.0.1:{gcs_port}", RATES, params=GCS_ONLY_PARAMS)
    )
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{gcs_port}", source_system=255)
    sim = SitlProcess(scenario, tmp / "run")
    info = {"base": base, "gcs": gcs, "sim": sim, "out": tmp / "run"}
    try:
        probe = connect(base)
        heartbeat_from(probe, 1, timeout_s=60.0)  # first start may compile the physics kernel
        yield info
    finally:
        sim.stop()
        gcs.close()


def port(fleet: dict[str, Any], vessel: int) -> int:
    return int(fleet["base"]) + vessel


def test_heartbeat_looks_like_a_rover_boat(fleet: dict[str, Any]) -> None:
    conn = connect(port(fleet, 1))
    hb = heartbeat_from(conn, 2)
    assert hb.get_srcComponent() == 1
    assert hb.type == MAV.MAV_TYPE_SURFACE_BOAT
    assert hb.autopilot == MAV.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert hb.base_mode & MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not hb.base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.custom_mode == 4  # HOLD
    assert hb.system_status == MAV.MAV_STATE_STANDBY
    assert hb.mavlink_version == 3
    # pymavlink's own mode mapping reads it as an ArduPilot Rover
    assert mavutil.mode_string_v10(hb) == "HOLD"


def _measure_rates(conn: Any, sysid: int, seconds: float) -> dict[str, float]:
    stamps: dict[str, list[float]] = {}
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        msg = conn.recv_match(blocking=True, timeout=0.1)
        if msg is None or msg.get_srcSystem() != sysid:
            continue
        kind = msg.get_type()
        if hasattr(msg, "time_boot_ms"):
            t = msg.time_boot_ms * 1e-3
        elif kind in ("ODOMETRY", "HOME_POSITION", "GPS_GLOBAL_ORIGIN"):
            t = msg.time_usec * 1e-6
        else:
            t = time.monotonic()
        stamps.setdefault(kind, []).append(t)
    return {k: (len(v) - 1) / (v[-1] - v[0]) for k, v in stamps.items() if len(v) > 2}


def test_every_telemetry_message_at_its_configured_rate(fleet: dict[str, Any]) -> None:
    conn = connect(port(fleet, 2))
    heartbeat_from(conn, 3)
    rates = _measure_rates(conn, 3, 4.0)
    for name, expected in RATES.items():
        assert name in rates, name
        assert rates[name] == pytest.approx(expected, rel=0.10), name


def test_telemetry_carries_position_and_simulated_time(fleet: dict[str, Any]) -> None:
    conn = connect(port(fleet, 3))
    gpi = wait_for(conn, lambda m: m.get_type() == "GLOBAL_POSITION_INT", 2.0)
    origin = wait_for(conn, lambda m: m.get_type() == "GPS_GLOBAL_ORIGIN", 3.0)
    local = wait_for(conn, lambda m: m.get_type() == "LOCAL_POSITION_NED", 2.0)
    assert (origin.latitude, origin.longitude) == (634305000, 103951000)
    assert local.y == pytest.approx(60.0, abs=1e-3)  # vessel 3 starts 60 m east of the datum
    assert gpi.lon > origin.longitude and abs(gpi.lat - origin.latitude) < 10
    sys_time = wait_for(conn, lambda m: m.get_type() == "SYSTEM_TIME", 2.0)
    assert abs(sys_time.time_unix_usec * 1e-6 - time.time()) < 5.0


def test_mode_and_arming_are_acknowledged(fleet: dict[str, Any]) -> None:
    conn = connect(port(fleet, 4))
    sysid = 5
    ack = command(conn, sysid, MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack.result == MAV.MAV_RESULT_ACCEPTED
    assert (ack.target_system, ack.target_component) == (255, 190)
    heartbeat_from(conn, sysid, when=lambda m: bool(m.base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED))
    ack = command(conn, sysid, MAV.MAV_CMD_DO_SET_MODE, MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0)
    assert ack.result == MAV.MAV_RESULT_ACCEPTED
    wait_for(conn, lambda m: m.get_type() == "STATUSTEXT" and m.text == "Mode MANUAL", 1.0)
    hb = heartbeat_from(conn, sysid, when=lambda m: m.custom_mode == 0)
    assert hb.base_mode & MAV.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
    # a follower has no mission: AUTO is denied; an unknown command is unsupported
    ack = command(conn, sysid, MAV.MAV_CMD_DO_SET_MODE, MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 10)
    assert ack.result == MAV.MAV_RESULT_DENIED
    assert command(conn, sysid, MAV.MAV_CMD_NAV_TAKEOFF).result == MAV.MAV_RESULT_UNSUPPORTED
    # the legacy SET_MODE message is acked as ArduPilot does, with command = its msg id (11)
    conn.mav.set_mode_send(sysid, MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4)
    ack = wait_for(conn, lambda m: m.get_type() == "COMMAND_ACK" and m.command == 11, 2.0)
    assert ack.result == MAV.MAV_RESULT_ACCEPTED
    heartbeat_from(conn, sysid, when=lambda m: m.custom_mode == 4)
    assert command(conn, sysid, MAV.MAV_CMD_COMPONENT_ARM_DISARM, 0).result == 0
    heartbeat_from(conn, sysid, when=lambda m: not m.base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED)


def _drive(conn: Any, sysid: int, seconds: float, throttle: int, steering: int) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        conn.mav.manual_control_send(sysid, 0, steering, throttle, 0, 0)
        conn.recv_match(blocking=True, timeout=0.05)


def test_manual_control_forward_and_steering_sign(fleet: dict[str, Any]) -> None:
    """Throttle moves the boat along its heading; positive steering yaws it to starboard."""
    conn = connect(port(fleet, 5))
    sysid = 6
    arm_manual(conn, sysid)
    start = odometry(conn, sysid)
    _drive(conn, sysid, 1.5, throttle=600, steering=0)
    moved = odometry(conn, sysid)
    assert moved.vx > 0.2  # body surge speed
    assert moved.x - start.x > 0.1  # forward = north at heading 0
    assert abs(moved.y - start.y) < 1e-3
    assert abs(moved.yawspeed) < 1e-6
    _drive(conn, sysid, 1.0, throttle=600, steering=500)
    turning = odometry(conn, sysid)
    assert turning.yawspeed > 0.05  # NED: positive yaw rate, north towards east
    _drive(conn, sysid, 1.0, throttle=600, steering=-500)
    assert odometry(conn, sysid).yawspeed < turning.yawspeed


def test_rc_override_drives_too(fleet: dict[str, Any]) -> None:
    conn = connect(port(fleet, 6))
    sysid = 7
    arm_manual(conn, sysid)
    end = time.monotonic() + 1.5
    while time.monotonic() < end:
        conn.mav.rc_channels_override_send(sysid, 1, 1500, 65535, 1900, 65535, 0, 0, 0, 0)
        conn.recv_match(blocking=True, timeout=0.05)
    assert odometry(conn, sysid).vx > 0.2


def test_wrong_target_or_unauthorised_source_changes_nothing(fleet: dict[str, Any]) -> None:
    sysid = 8
    intruder = connect(port(fleet, 7), sysid=77, compid=1)
    intruder.mav.command_long_send(
        sysid, 1, MAV.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0
    )
    with pytest.raises(AssertionError):
        wait_for(intruder, lambda m: m.get_type() == "COMMAND_ACK", 1.0)
    hb = heartbeat_from(intruder, sysid)
    assert not hb.base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED

    gcs = connect(port(fleet, 7))
    arm_manual(gcs, sysid)
    end = time.monotonic() + 0.8
    while time.monotonic() < end:
        intruder.mav.manual_control_send(sysid, 0, 0, 1000, 0, 0)  # right target, wrong source
        gcs.mav.manual_control_send(99, 0, 0, 1000, 0, 0)  # right source, wrong target
        time.sleep(0.02)
    assert abs(odometry(gcs, sysid).vx) < 1e-9


def test_the_last_setpoint_drives_until_hold_follows_the_silent_gcs(
    fleet: dict[str, Any],
) -> None:
    """Rover's rules on the fleet's parameter file, judged on simulated time (telemetry
    stamps): the override expires after RC_OVERRIDE_TIME (1 s), but without a receiver Rover
    keeps the channels' last reading, and the last setpoint still drives; the GCS failsafe,
    2 s of silence (FS_GCS_TIMEOUT) and then FS_TIMEOUT (1.5 s), sends the vessel to HOLD."""
    conn = connect(port(fleet, 8))
    sysid = 9
    arm_manual(conn, sysid)
    _drive(conn, sysid, 0.5, throttle=300, steering=0)
    drain(conn)

    def listen(predicate: Any, timeout_s: float, what: str) -> Any:
        return wait_for(conn, predicate, timeout_s, what, beat=False)  # a GCS gone silent

    def own_odometry(m: Any) -> bool:
        return bool(m.get_type() == "ODOMETRY" and m.get_srcSystem() == sysid)

    stopped_s = listen(own_odometry, 2.0, "ODOMETRY").time_usec * 1e-6  # after the last one
    coasting = listen(
        lambda m: own_odometry(m) and m.time_usec * 1e-6 >= stopped_s + 1.3,
        3.0,
        "ODOMETRY 1.3 s later",
    )
    later = listen(
        lambda m: own_odometry(m) and m.time_usec >= coasting.time_usec + 300_000,
        3.0,
        "ODOMETRY 0.3 s after",
    )
    assert later.vx > coasting.vx  # the expired override's reading still thrusts
    listen(lambda m: m.get_type() == "STATUSTEXT" and m.text == "GCS Failsafe", 6.0, "failsafe")
    failed = listen(own_odometry, 2.0, "ODOMETRY")
    failed_s = failed.time_usec * 1e-6
    assert 3.4 < failed_s - stopped_s < 3.7  # 2 s + 1.5 s of simulated time
    held = listen(
        lambda m: own_odometry(m) and m.time_usec >= failed.time_usec + 300_000,
        3.0,
        "ODOMETRY 0.3 s into HOLD",
    )
    assert held.vx < failed.vx  # HOLD: no thrust, it coasts down
    hb = listen(
        lambda m: m.get_type() == "HEARTBEAT" and m.get_srcSystem() == sysid, 4.0, "HEARTBEAT"
    )
    assert hb.custom_mode == 4 and hb.system_status == MAV.MAV_STATE_CRITICAL
    assert hb.base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED  # still armed, holding
    # the GCS heard again: the failsafe clears, the vessel stays in HOLD
    wait_for(conn, lambda m: m.get_type() == "STATUSTEXT" and "Cleared" in m.text, 4.0)
    hb = heartbeat_from(conn, sysid, timeout_s=4.0, when=lambda m: m.system_status != 5)
    assert hb.custom_mode == 4


def test_a_setpoint_from_the_vessels_own_sysid_is_dropped_and_the_companion_still_drives(
    fleet: dict[str, Any],
) -> None:
    """ArduPilot takes setpoints from GCS ids only: a companion sending as its vessel's own
    system id is ignored (and counted here); the companion's default identity drives."""
    from usvlink.mavlink.link import AutopilotLink
    from usvlink.scenario import MavlinkConfig

    sysid = 11
    gcs = connect(port(fleet, 10))
    arm_manual(gcs, sysid)
    own_id = connect(port(fleet, 10), sysid=sysid, compid=191)
    end = time.monotonic() + 1.0
    while time.monotonic() < end:
        own_id.mav.manual_control_send(sysid, 0, 0, 1000, 0, 0)
        time.sleep(0.02)
    drain(gcs)
    assert abs(odometry(gcs, sysid).vx) < 1e-9
    defaults = MavlinkConfig()
    with AutopilotLink(
        f"udpout:127.0.0.1:{port(fleet, 10)}",
        defaults.companion_sysid,
        defaults.companion_compid,
        sysid,
    ) as link:
        end = time.monotonic() + 1.5
        while time.monotonic() < end:
            link.manual_control(0.8, 0.0)
            link.poll()
            time.sleep(0.02)
        drain(gcs)
        assert odometry(gcs, sysid).vx > 0.2


def _streaming(fleet: dict[str, Any], vessel: int, message_id: int, interval_us: int) -> Any:
    """A ground station's connection to ``vessel`` (system id ``vessel + 1``) that has asked
    for ``message_id`` every ``interval_us`` (SET_MESSAGE_INTERVAL, accepted)."""
    conn = connect(port(fleet, vessel))
    heartbeat_from(conn, vessel + 1)
    ack = command(conn, vessel + 1, MAV.MAV_CMD_SET_MESSAGE_INTERVAL, message_id, interval_us)
    assert ack.result == MAV.MAV_RESULT_ACCEPTED
    return conn


def test_set_message_interval_and_request_message(fleet: dict[str, Any]) -> None:
    sysid = 10
    conn = _streaming(fleet, 9, MAV.MAVLINK_MSG_ID_ATTITUDE, 100_000)
    time.sleep(0.3)
    assert _measure_rates(conn, sysid, 2.0)["ATTITUDE"] == pytest.approx(10.0, rel=0.1)
    ack = command(conn, sysid, MAV.MAV_CMD_REQUEST_MESSAGE, MAV.MAVLINK_MSG_ID_HOME_POSITION)
    assert ack.result == MAV.MAV_RESULT_ACCEPTED
    home = wait_for(conn, lambda m: m.get_type() == "HOME_POSITION", 0.5)
    assert home.y == pytest.approx(180.0)
    conn.mav.request_data_stream_send(sysid, 1, MAV.MAV_DATA_STREAM_POSITION, 4, 1)
    time.sleep(0.3)
    assert _measure_rates(conn, sysid, 2.5)["GLOBAL_POSITION_INT"] == pytest.approx(4.0, rel=0.1)


def test_rc_channels_report_what_the_channels_read(fleet: dict[str, Any]) -> None:
    """RC_CHANNELS, asked for by SET_MESSAGE_INTERVAL, reports each channel's reading
    (``GCS_MAVLINK::send_rc_channels``): nothing (0) before any setpoint, then the PWMs a
    MANUAL_CONTROL lands on (``GCS_MAVLINK::manual_override`` onto RC1 and RC3's ranges); no
    receiver is fitted, so no valid channels and an unknown RSSI."""
    sysid = 12
    conn = _streaming(fleet, 11, MAV.MAVLINK_MSG_ID_RC_CHANNELS, 50_000)

    def report(m: Any) -> bool:
        return bool(m.get_type() == "RC_CHANNELS" and m.get_srcSystem() == sysid)

    first = wait_for(conn, report, 2.0)
    assert (first.chan1_raw, first.chan3_raw) == (0, 0)
    assert first.chancount == 0 and first.rssi == 255
    arm_manual(conn, sysid)
    rc = {name: SPECS[name].default for name in ("RC1_MIN", "RC1_MAX", "RC3_MIN", "RC3_MAX")}
    expected = (
        axis_to_pwm(500, int(rc["RC1_MIN"]), int(rc["RC1_MAX"])),
        axis_to_pwm(600, int(rc["RC3_MIN"]), int(rc["RC3_MAX"])),
    )
    assert expected == (1700, 1740)
    seen = None
    deadline = time.monotonic() + 3.0
    while time.monotonic() < deadline and seen != expected:
        conn.mav.manual_control_send(sysid, 0, 500, 600, 0, 0)
        msg = conn.recv_match(blocking=True, timeout=0.02)
        if msg is not None and report(msg):
            seen = (msg.chan1_raw, msg.chan3_raw)
    assert seen == expected


def test_fleet_gcs_stream_sees_every_vessel_and_commands_back(fleet: dict[str, Any]) -> None:
    gcs = fleet["gcs"]
    seen: set[int] = set()
    deadline = time.monotonic() + 5.0
    while len(seen) < VESSELS and time.monotonic() < deadline:
        m = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
        if m is not None:
            seen.add(m.get_srcSystem())
    assert seen == set(range(1, VESSELS + 1))
    # commands sent back on the GCS link reach the addressed vessel only
    gcs.mav.srcSystem = 255
    # this one socket reads every vessel's fast streams: resend as a ground station does
    ack = command(gcs, 1, MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1, timeout_s=6.0, attempts=3)
    assert ack.result == MAV.MAV_RESULT_ACCEPTED
    ack = command(gcs, 1, MAV.MAV_CMD_DO_SET_MODE, 1, 10, timeout_s=6.0, attempts=3)
    assert ack.result == MAV.MAV_RESULT_ACCEPTED  # the leader runs its path in AUTO
    drain(gcs)
    start = wait_for(
        gcs, lambda m: m.get_type() == "GLOBAL_POSITION_INT" and m.get_srcSystem() == 1, 2.0
    )
    time.sleep(1.0)
    drain(gcs)
    later = wait_for(
        gcs, lambda m: m.get_type() == "GLOBAL_POSITION_INT" and m.get_srcSystem() == 1, 2.0
    )
    assert later.lat > start.lat  # 0.2 m/s north
    assert later.vx == pytest.approx(20, abs=1)


def test_parameters_download_typed_and_a_set_takes_effect(fleet: dict[str, Any]) -> None:
    conn = connect(port(fleet, 3))
    heartbeat_from(conn, 4)
    conn.mav.param_request_list_send(4, 1)
    values = {}
    deadline = time.monotonic() + 3.0
    while time.monotonic() < deadline:
        m = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.2)
        if m is not None:
            values[m.param_id] = m
            if len(values) == m.param_count:
                break
    assert values["SYSID_THISMAV"].param_value == 4.0
    assert values["SYSID_THISMAV"].param_type == MAV.MAV_PARAM_TYPE_INT32
    assert values["FRAME_CLASS"].param_value == 2.0  # boat
    assert values["FS_TIMEOUT"].param_value == pytest.approx(1.5)
    assert values["FS_TIMEOUT"].param_type == MAV.MAV_PARAM_TYPE_REAL32
    assert sorted(v.param_index for v in values.values()) == list(range(len(values)))

    def param_set(name: bytes, value: float) -> Any:
        conn.mav.param_set_send(4, 1, name, value, MAV.MAV_PARAM_TYPE_REAL32)
        key = name.decode()
        return wait_for(conn, lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == key, 2.0)

    assert param_set(b"FS_TIMEOUT", 2.0).param_value == pytest.approx(2.0)
    assert param_set(b"FS_TIMEOUT", 500.0).param_value == pytest.approx(2.0)  # out of range
    assert param_set(b"SYSID_THISMAV", 9.0).param_value == 4.0  # read-only
    # SR2_ (the companion's port, TELEM2): this link's stream rates as the table started them,
    # a group at its fastest message's rate
    group = max(RATES["GLOBAL_POSITION_INT"], RATES["LOCAL_POSITION_NED"])
    assert values["SR2_POSITION"].param_value == pytest.approx(group)
    assert param_set(b"SR2_POSITION", 4.0).param_value == pytest.approx(4.0)
    drain(conn)
    assert _measure_rates(conn, 4, 2.5)["GLOBAL_POSITION_INT"] == pytest.approx(4.0, rel=0.1)
    # 255 no longer a GCS id (245-250): it is not heard from now on (MAV_OPTIONS 1)
    arm_manual(conn, 4)
    assert param_set(b"MAV_GCS_SYSID_HI", 250.0).param_value == 250.0
    end = time.monotonic() + 1.0
    while time.monotonic() < end:
        conn.mav.manual_control_send(4, 0, 0, 1000, 0, 0)  # from 255
        time.sleep(0.02)
    drain(conn)
    assert abs(odometry(conn, 4).vx) < 1e-9


def test_autopilot_version_and_a_fast_ftp_refusal(fleet: dict[str, Any]) -> None:
    conn = connect(port(fleet, 9))
    heartbeat_from(conn, 10)
    ack = command(conn, 10, MAV.MAV_CMD_REQUEST_MESSAGE, MAV.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert ack.result == MAV.MAV_RESULT_ACCEPTED
    version = wait_for(conn, lambda m: m.get_type() == "AUTOPILOT_VERSION", 2.0)
    assert version.capabilities & MAV.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert version.capabilities & MAV.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    payload = [0] * 251
    payload[0:4] = [41, 0, 0, 4]  # seq 41, OpenFileRO ("@PARAM/param.pck", as MAVProxy asks)
    sent = time.monotonic()
    conn.mav.file_transfer_protocol_send(0, 10, 1, payload)
    nak = wait_for(conn, lambda m: m.get_type() == "FILE_TRANSFER_PROTOCOL", 2.0)
    assert time.monotonic() - sent < 1.0
    assert list(nak.payload[:6]) == [42, 0, 0, 129, 1, 4]  # seq + 1, NAK, size 1, of OpenFileRO


def test_a_second_simulator_on_the_same_ports_fails_cleanly(
    fleet: dict[str, Any], tmp_path: Path
) -> None:
    scenario = Path(fleet["out"]) / "scenario.toml"
    other = SitlProcess(scenario, tmp_path / "other")
    _, err = other.proc.communicate(timeout=60)
    assert other.proc.returncode == 2
    assert "cannot bind udp 127.0.0.1:" in err and "Traceback" not in err


def test_junk_flood_does_not_stop_telemetry(fleet: dict[str, Any]) -> None:
    conn = connect(port(fleet, 2))
    heartbeat_from(conn, 3)
    flood = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    target = ("127.0.0.1", port(fleet, 2))
    good = connect(port(fleet, 2))
    frames = [os.urandom(n) for n in (1, 7, 40, 280)]
    # a valid frame with its CRC broken, a truncated one, and an unknown message id
    hb = good.mav.heartbeat_encode(6, 8, 0, 0, 0).pack(good.mav)
    frames += [
        hb[:-1] + bytes([hb[-1] ^ 0xFF]),
        hb[:9],
        b"\xfd\x00\x00\x00\x00\xff\x01\xee\xee\xee\x00\x00",
    ]
    sent = 0
    end = time.monotonic() + 3.0
    stamps = []
    while time.monotonic() < end:
        for f in frames:
            flood.sendto(f, target)
            sent += 1
        msg = conn.recv_match(type="ODOMETRY", blocking=False)
        while msg is not None:
            stamps.append(msg.time_usec * 1e-6)
            msg = conn.recv_match(type="ODOMETRY", blocking=False)
    flood.close()
    time.sleep(0.2)
    while (msg := conn.recv_match(type="ODOMETRY", blocking=False)) is not None:
        stamps.append(msg.time_usec * 1e-6)
    assert sent > 10_000
    rate = (len(stamps) - 1) / (stamps[-1] - stamps[0])
    assert rate == pytest.approx(200.0, rel=0.1)
    sys_status = wait_for(conn, lambda m: m.get_type() == "SYS_STATUS", 2.0)
    assert sys_status.errors_comm > 0  # junk is counted


@pytest.mark.realtime
def test_sigint_stops_fast_and_leaves_complete_logs(tmp_path: Path) -> None:
    """A simulator of its own: provoke each counter, stop it with SIGINT, read what it left."""
    vessels = 3
    base = free_port_block(vessels)
    scenario = tmp_path / "line.toml"
    scenario.write_text(line_fleet_toml(vessels, base, "", RATES, params=GCS_ONLY_PARAMS))
    sim = SitlProcess(scenario, tmp_path / "run")
    try:
        gcs = connect(base + 1)
        heartbeat_from(gcs, 2, timeout_s=60.0)
        arm_manual(gcs, 2)
        intruder = connect(base + 1, sysid=77, compid=1)
        for _ in range(5):
            intruder.mav.manual_control_send(2, 0, 0, 1000, 0, 0)  # wrong source
            gcs.mav.manual_control_send(99, 0, 0, 1000, 0, 0)  # wrong target
            gcs.mav.manual_control_send(2, 0, 0, 5000, 0, 0)  # out of range: full scale
        junk = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        for _ in range(50):
            junk.sendto(os.urandom(40), ("127.0.0.1", base + 2))
        junk.close()
        drain(gcs)
        # the setpoints made 255 a GCS seen: silent 2 s, then 1.5 s, HOLD
        wait_for(
            gcs,
            lambda m: m.get_type() == "STATUSTEXT" and m.text == "GCS Failsafe",
            8.0,
            beat=False,
        )
        assert command(gcs, 2, MAV.MAV_CMD_COMPONENT_ARM_DISARM, 0).result == 0
        assert sim.proc.poll() is None
    finally:
        rc, elapsed, _out, err = sim.stop(signal.SIGINT)
    assert rc == 0, err
    assert elapsed < 5.0  # a deadline for Ctrl-C, not a measurement
    run = tmp_path / "run"
    summary = json.loads((run / "summary.json").read_text())
    assert summary["mode"] == "sitl"
    auto = summary["autopilots"]
    assert auto["1"]["counters"]["dropped_not_gcs"] >= 1
    assert auto["1"]["counters"]["dropped_not_addressed"] >= 1
    assert auto["1"]["counters"]["setpoint_axis_clamped"] >= 1
    assert auto["1"]["counters"]["failsafe"] == 1
    assert auto["2"]["bad_frames"] >= 1
    # every vessel's tlog parses to its end and holds what was sent and received
    for vid in range(vessels):
        log = mavutil.mavlink_connection(str(run / f"vessel-{vid}.tlog"))
        kinds: dict[str, int] = {}
        last = None
        while (m := log.recv_match()) is not None:
            kinds[m.get_type()] = kinds.get(m.get_type(), 0) + 1
            last = m
        assert kinds.get("HEARTBEAT", 0) > 2, vid
        assert last is not None
    log = mavutil.mavlink_connection(str(run / "vessel-1.tlog"))
    arms = []
    while (m := log.recv_match(type=["COMMAND_LONG", "COMMAND_ACK"])) is not None:
        if m.command == MAV.MAV_CMD_COMPONENT_ARM_DISARM:
            arms.append((m.get_type(), m.get_srcSystem()))
    assert arms == [("COMMAND_LONG", 255), ("COMMAND_ACK", 2)] * 2
    # the time series reaches the moment of the stop
    csv_rows = (run / "vessel-0.csv").read_text().strip().splitlines()
    assert float(csv_rows[-1].split(",")[0]) > 1.0
    assert not math.isnan(summary["pairs"]["1-0"]["min_distance_m"])
