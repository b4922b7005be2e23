"""Telemetry frames: the hot-path ODOMETRY framer against pymavlink, scalings, sequence numbers,
and what a report sent at the instant of a read of the RC input shows."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st
from pymavlink import mavutil

from sitl.autopilot.telemetry import VehicleSnapshot, encode, micros, odometry_frame_at
from sitl.run import FleetSim
from sitl.scenario import load_world
from sitl.synthetic import GCS_ONLY_PARAMS, free_port_block, line_fleet_toml
from usvlink.geodesy import Datum, ned_to_geodetic
from usvlink.mavlink.codec import (
    MAV,
    DatagramParser,
    ManualControl,
    RoverMode,
    frame,
    heading_cdeg,
    quaternion_yaw,
)

DATUM = Datum(63.4305, 10.3951, 0.0)


def snapshot(**kw: float) -> VehicleSnapshot:
    base = dict(
        t_s=12.345678,
        north_m=3.5,
        east_m=-7.25,
        psi_rad=2.9,
        u_mps=0.4,
        v_mps=-0.05,
        r_radps=0.12,
        home_north_m=0.0,
        home_east_m=0.0,
        throttle=0.3,
        base_mode=129,
        custom_mode=0,
        system_status=4,
        errors_comm=0,
        load_permille=10,
    )
    base.update(kw)
    return VehicleSnapshot(**base)  # type: ignore[arg-type]


def _odometry_frame(mav: MAV.MAVLink, snap: VehicleSnapshot) -> bytes:
    """The hot-path framer, on a snapshot's pose."""
    return odometry_frame_at(
        mav,
        micros(snap.t_s) + snap.booted_us,
        snap.north_m,
        snap.east_m,
        snap.psi_rad,
        snap.u_mps,
        snap.v_mps,
        snap.r_radps,
    )


@given(
    t=st.floats(0, 1e5),
    x=st.floats(-1e4, 1e4),
    y=st.floats(-1e4, 1e4),
    psi=st.floats(-10, 10),
    u=st.floats(-5, 5),
    r=st.floats(-2, 2),
)
def test_fast_odometry_frame_equals_pymavlink(
    t: float, x: float, y: float, psi: float, u: float, r: float
) -> None:
    fast = MAV.MAVLink(None, srcSystem=7, srcComponent=1)
    slow = MAV.MAVLink(None, srcSystem=7, srcComponent=1)
    fast.seq = slow.seq = 254
    snap = snapshot(t_s=t, north_m=x, east_m=y, psi_rad=psi, u_mps=u, r_radps=r)
    for _ in range(3):  # and the sequence number wraps the same way
        assert _odometry_frame(fast, snap) == frame(slow, encode("ODOMETRY", slow, snap, DATUM, 0))
    assert fast.seq == slow.seq == 1


def test_frames_parse_back_with_sequence_numbers() -> None:
    mav = MAV.MAVLink(None, srcSystem=3, srcComponent=1)
    parser = DatagramParser()
    seqs = []
    for name in ("HEARTBEAT", "ODOMETRY", "GLOBAL_POSITION_INT", "ATTITUDE", "SYSTEM_TIME"):
        data = (
            frame(mav, encode(name, mav, snapshot(), DATUM, 1_700_000_000_000_000))
            if name != "ODOMETRY"
            else _odometry_frame(mav, snapshot())
        )
        (msg,) = parser.parse(data)
        assert msg.get_type() == name
        assert msg.get_srcSystem() == 3
        seqs.append(msg.get_seq())
    assert seqs == [0, 1, 2, 3, 4]
    odom = next(iter(parser.parse(_odometry_frame(mav, snapshot()))))
    assert odom.time_usec == 12345678
    assert quaternion_yaw(odom.q) == pytest.approx(2.9, abs=1e-6)
    assert (odom.vx, odom.yawspeed) == pytest.approx((0.4, 0.12))
    assert math.isnan(odom.pose_covariance[0])


def test_global_position_scalings() -> None:
    mav = MAV.MAVLink(None, 1, 1)
    snap = snapshot(north_m=100.0, east_m=0.0, psi_rad=0.0)
    msg = encode("GLOBAL_POSITION_INT", mav, snap, DATUM, 0)
    lat, lon = ned_to_geodetic(100.0, 0.0, DATUM)
    assert msg.lat == round(lat * 1e7) and msg.lon == round(lon * 1e7)
    assert msg.vx == 40  # cm/s north
    assert msg.hdg == 0
    assert heading_cdeg(-0.01) == 35943


def test_stamps_are_the_step_times_in_whole_microseconds() -> None:
    """Simulated time is steps x 1 ms: every ODOMETRY and every time_boot_ms carries that
    step's exact microsecond and millisecond (int(t * 1e6) put 11.085 s at 11 084 999 us)."""
    parser = DatagramParser()
    mav = MAV.MAVLink(None, srcSystem=1, srcComponent=1)
    short = 0
    for steps in range(10_000, 40_000, 5):
        snap = snapshot(t_s=steps * 0.001)
        short += int(snap.t_s * 1e6) != steps * 1000
        (odo,) = parser.parse(_odometry_frame(mav, snap))
        assert odo.time_usec == steps * 1000
        (att,) = parser.parse(frame(mav, encode("ATTITUDE", mav, snap, DATUM, 0)))
        assert att.time_boot_ms == steps
    assert short > 0  # the truncation this replaced was wrong somewhere in the range


def test_the_origin_decodes_to_the_datum_it_was_sent_from() -> None:
    """GPS_GLOBAL_ORIGIN's 1e-7 degree integers: a datum on that grid comes back as the same
    floats (value * 1e-7 gave 63.430499999999995, 1.3 nm south), so the companion's origin
    offset is exactly zero."""
    from usvlink.geodesy import geodetic_to_ned
    from usvlink.mavlink.codec import deg_e7, from_deg_e7

    lat, lon = from_deg_e7(deg_e7(DATUM.lat_deg)), from_deg_e7(deg_e7(DATUM.lon_deg))
    assert (lat, lon) == (DATUM.lat_deg, DATUM.lon_deg)
    assert geodetic_to_ned(lat, lon, DATUM) == (0.0, 0.0)


def test_telemetry_at_a_read_reports_that_read(tmp_path: Path) -> None:
    """Rover's main-loop tick runs ``read_radio`` first and the GCS task's sends after it, so
    an RC_CHANNELS sent at the instant of a read shows what that read took. A setpoint handled
    between two reads shows from the next read's report on, never in one sent before it."""
    scenario = tmp_path / "line.toml"
    rates = {"ODOMETRY": 50.0, "RC_CHANNELS": 50.0}  # both on the reads' 20 ms grid
    scenario.write_text(
        line_fleet_toml(2, free_port_block(2), "", rates, params=dict(GCS_ONLY_PARAMS))
    )
    with FleetSim(load_world(scenario), tmp_path / "run", bus=False) as sim:
        ap = sim.endpoints[1].autopilot
        ap._arm(True, 0.0)
        ap._set_mode(RoverMode.MANUAL, 0.0)
        period = ap._read_period_s
        assert period == pytest.approx(0.02)
        sim._advance_to(0.2)
        handled_s = 0.2 + period / 2  # between the reads at 0.20 and 0.22 s
        sim._advance_to(handled_s)
        ap.handle_manual_control(
            ManualControl(255, 190, ap.config.sysid, 0, 500, 600, 0), handled_s
        )
        sim._advance_to(0.3)
    reports = []
    log = mavutil.mavlink_connection(str(tmp_path / "run" / "vessel-1.tlog"))
    while (m := log.recv_match(type="RC_CHANNELS")) is not None:
        reports.append((m.time_boot_ms, m.chan1_raw, m.chan3_raw))
    by_ms = {ms: (c1, c3) for ms, c1, c3 in reports}
    assert by_ms[200] == (0, 0)  # the read at 0.20 s found nothing
    assert by_ms[220] == (1700, 1740)  # the read at 0.22 s took it, and its report says so
    assert all(by_ms[ms] == (1700, 1740) for ms in by_ms if ms >= 220)
