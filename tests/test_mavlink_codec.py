"""The MAVLink codec: scalings, the hot-path framer against pymavlink, the datagram parser."""

from __future__ import annotations

import math
import os

import pytest
from hypothesis import given
from hypothesis import strategies as st

from sitl.autopilot.telemetry import VehicleSnapshot, encode, odometry_frame
from usvlink.geodesy import Datum, geodetic_to_ned, ned_to_geodetic
from usvlink.mavlink.codec import (
    MAV,
    DatagramParser,
    axis_from_unit,
    decode_manual_control,
    frame,
    heading_cdeg,
    pwm_from_unit,
    quaternion_yaw,
    unit_from_axis,
    unit_from_pwm,
    yaw_quaternion,
)

DATUM = Datum(63.4305, 10.3951, 0.0)


def snapshot(**kw: float) -> VehicleSnapshot:
    base = dict(
        t_s=12.345678,
        x_m=3.5,
        y_m=-7.25,
        psi_rad=2.9,
        u_mps=0.4,
        v_mps=-0.05,
        r_radps=0.12,
        home_x_m=0.0,
        home_y_m=0.0,
        throttle=0.3,
        base_mode=129,
        custom_mode=0,
        system_status=4,
        errors_comm=0,
        load_permille=10,
    )
    base.update(kw)
    return VehicleSnapshot(**base)  # type: ignore[arg-type]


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
    snap = snapshot(t_s=t, x_m=x, y_m=y, psi_rad=psi, u_mps=u, r_radps=r)
    for _ in range(3):  # and the sequence number wraps the same way
        assert odometry_frame(fast, snap) == frame(slow, encode("ODOMETRY", slow, snap, DATUM, 0))
    assert fast.seq == slow.seq == 1


def test_frames_parse_back_with_sequence_numbers() -> None:
    mav = MAV.MAVLink(None, srcSystem=3, srcComponent=1)
    parser = DatagramParser()
    seqs = []
    for name in ("HEARTBEAT", "ODOMETRY", "GLOBAL_POSITION_INT", "ATTITUDE", "SYSTEM_TIME"):
        data = (
            frame(mav, encode(name, mav, snapshot(), DATUM, 1.7e9))
            if name != "ODOMETRY"
            else odometry_frame(mav, snapshot())
        )
        (msg,) = parser.parse(data)
        assert msg.get_type() == name
        assert msg.get_srcSystem() == 3
        seqs.append(msg.get_seq())
    assert seqs == [0, 1, 2, 3, 4]
    odom = next(iter(parser.parse(odometry_frame(mav, snapshot()))))
    assert odom.time_usec == 12345678
    assert quaternion_yaw(odom.q) == pytest.approx(2.9, abs=1e-6)
    assert (odom.vx, odom.yawspeed) == pytest.approx((0.4, 0.12))
    assert math.isnan(odom.pose_covariance[0])


def test_global_position_scalings() -> None:
    mav = MAV.MAVLink(None, 1, 1)
    msg = encode("GLOBAL_POSITION_INT", mav, snapshot(x_m=100.0, y_m=0.0, psi_rad=0.0), DATUM, 0)
    lat, lon = ned_to_geodetic(100.0, 0.0, DATUM)
    assert msg.lat == round(lat * 1e7) and msg.lon == round(lon * 1e7)
    assert msg.vx == 40  # cm/s north
    assert msg.hdg == 0
    assert heading_cdeg(-0.01) == 35943


@given(st.floats(-5000, 5000), st.floats(-5000, 5000))
def test_geodesy_round_trip(north: float, east: float) -> None:
    lat, lon = ned_to_geodetic(north, east, DATUM)
    n2, e2 = geodetic_to_ned(lat, lon, DATUM)
    assert (n2, e2) == pytest.approx((north, east), abs=1e-6)


def test_geodesy_scale_at_the_datum() -> None:
    lat, _ = ned_to_geodetic(1000.0, 0.0, DATUM)
    assert (lat - DATUM.lat_deg) * 111_000 == pytest.approx(1000.0, rel=0.01)


def test_setpoint_scalings() -> None:
    assert unit_from_axis(1000) == 1.0 and unit_from_axis(-500) == -0.5
    assert unit_from_axis(1001) is None and unit_from_axis(32767) is None
    assert axis_from_unit(2.0) == 1000 and axis_from_unit(-0.25) == -250
    assert unit_from_pwm(1500) == 0.0 and unit_from_pwm(2000) == 1.0 and unit_from_pwm(1000) == -1.0
    assert unit_from_pwm(0) is None and unit_from_pwm(65535) is None and unit_from_pwm(2100) is None
    assert pwm_from_unit(0.5) == 1750


@given(st.floats(-math.pi, math.pi))
def test_yaw_quaternion_round_trip(psi: float) -> None:
    assert quaternion_yaw(yaw_quaternion(psi)) == pytest.approx(psi, abs=1e-9)


def test_parser_counts_and_drops_junk_without_losing_the_next_datagram() -> None:
    mav = MAV.MAVLink(None, 2, 1)
    good = frame(mav, mav.heartbeat_encode(11, 3, 129, 0, 4))
    parser = DatagramParser()
    assert len(list(parser.parse(good + b"\xfd\x09junk"))) == 1  # truncated tail dropped
    assert len(list(parser.parse(good))) == 1  # not glued to the junk before it
    bad_crc = good[:-1] + bytes([good[-1] ^ 0xFF])
    assert list(parser.parse(bad_crc)) == []
    for _ in range(500):
        list(parser.parse(os.urandom(64)))
    assert len(list(parser.parse(good))) == 1
    assert parser.stats.messages == 3
    assert parser.stats.bad_frames >= 3


@given(
    target=st.integers(0, 255),
    x=st.integers(-32768, 32767),
    y=st.integers(-32768, 32767),
    z=st.integers(-32768, 32767),
    r=st.integers(-32768, 32767),
    buttons=st.integers(0, 65535),
)
def test_fast_manual_control_decode_equals_pymavlink(
    target: int, x: int, y: int, z: int, r: int, buttons: int
) -> None:
    mav = MAV.MAVLink(None, srcSystem=9, srcComponent=191)
    data = frame(mav, mav.manual_control_encode(target, x, y, z, r, buttons))
    fast = decode_manual_control(data)
    (slow,) = DatagramParser().parse(data)
    assert fast is not None
    assert fast == (9, 191, slow.target, slow.x, slow.y, slow.z, slow.r, slow.aux1)


def test_fast_manual_control_decode_refuses_what_it_should_not_take() -> None:
    mav = MAV.MAVLink(None, srcSystem=9, srcComponent=191)
    data = frame(mav, mav.manual_control_encode(2, 0, 10, 500, 0, 0))
    assert decode_manual_control(data[:-1] + bytes([data[-1] ^ 1])) is None  # bad CRC
    assert decode_manual_control(data + data) is None  # two frames: the full parser's job
    assert decode_manual_control(data[:-3]) is None  # truncated
    other = frame(mav, mav.heartbeat_encode(6, 8, 0, 0, 0))
    assert decode_manual_control(other) is None
    assert decode_manual_control(os.urandom(40)) is None
