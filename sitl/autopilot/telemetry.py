"""Telemetry messages built from the simulated truth: plain values in, MAVLink out.

Time fields carry simulated time (time_boot_ms, time_usec since the simulator started).
"""

from __future__ import annotations

import math
from typing import NamedTuple

from pymavlink.dialects.v20.ardupilotmega import MAVLink, MAVLink_message

from usvlink._jit import jitable
from usvlink.control.angles import wrap
from usvlink.geodesy import Datum, ned_to_geodetic
from usvlink.mavlink.codec import (
    MAV,
    deg_e7,
    frame,
    frame_payload,
    heading_cdeg,
    yaw_quaternion,
)

SENSORS = int(
    MAV.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | MAV.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | MAV.MAV_SYS_STATUS_SENSOR_3D_MAG
    | MAV.MAV_SYS_STATUS_SENSOR_GPS
    | MAV.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | MAV.MAV_SYS_STATUS_AHRS
)
# No geofence is configured; report its health bit set ("not breached") as ArduPilot does,
# so that ground stations do not announce a breach.
HEALTH = SENSORS | int(MAV.MAV_SYS_STATUS_GEOFENCE)
NAN21 = [math.nan] + [0.0] * 20
#: RC_CHANNELS' rssi when no RSSI source is set up (``GCS_MAVLINK::receiver_rssi``)
RSSI_UNKNOWN = 255


class VehicleSnapshot(NamedTuple):
    """What telemetry reports of one vessel at one instant."""

    t_s: float
    north_m: float
    east_m: float
    psi_rad: float
    u_mps: float
    v_mps: float
    r_radps: float
    home_north_m: float
    home_east_m: float
    throttle: float  # [-1, 1]
    base_mode: int
    custom_mode: int
    system_status: int
    errors_comm: int
    load_permille: int
    mission_seq: int = 0
    mission_total: int = 0
    mission_state: int = 1  # MISSION_STATE_NO_MISSION
    #: how long the autopilot had been up at simulated t = 0, in microseconds: its telemetry
    #: clock reads that much more than simulated time (``[vessel.sim] booted_before_s``)
    booted_us: int = 0
    #: what RC channels 1-8 read, PWM us (0: nothing read yet), as RC_CHANNELS reports them
    rc_pwm: tuple[int, ...] = ()


def ground_velocity(psi: float, u: float, v: float) -> tuple[float, float]:
    """(north, east) velocity from body surge and sway."""
    c, s = math.cos(psi), math.sin(psi)
    return c * u - s * v, s * u + c * v


_ODOMETRY = MAV.MAVLink_odometry_message


@jitable
def micros(t_s: float) -> int:
    """The autopilot's clock in whole microseconds (``AP_HAL::micros64``) at simulated time
    ``t_s``. Simulated time is physics steps times their period, a float one rounding away
    from a whole microsecond: truncating it (``int``) put 11.085 s at 11 084 999 us."""
    return round(t_s * 1e6)


def odometry_frame_at(
    mav: MAVLink,
    usec: int,
    north_m: float,
    east_m: float,
    psi_rad: float,
    u_mps: float,
    v_mps: float,
    r_radps: float,
) -> bytes:
    """ODOMETRY, the controller's high-rate message: a pose at ``usec`` on the autopilot's
    clock, framed without a message object or a snapshot (``sitl.autopilot.endpoint`` sends
    it so unsigned: it needs nothing of the autopilot's status).

    The same fields as ``encode("ODOMETRY", ...)`` in wire order, spelled out because this runs
    200 times a second per vessel (a generic walk over the fields costs twice as much); a
    property test checks that the two give the same bytes.
    """
    qw, qx, qy, qz = yaw_quaternion(psi_rad)
    payload = _ODOMETRY.unpacker.pack(
        usec,
        north_m,
        east_m,
        0.0,
        qw,
        qx,
        qy,
        qz,
        u_mps,
        v_mps,
        0.0,
        0.0,
        0.0,
        r_radps,
        *NAN21,
        *NAN21,
        MAV.MAV_FRAME_LOCAL_NED,
        MAV.MAV_FRAME_BODY_FRD,
        0,
        MAV.MAV_ESTIMATOR_TYPE_AUTOPILOT,
        100,
    )
    return frame_payload(mav, _ODOMETRY.id, _ODOMETRY.crc_extra, payload)


def encode_frame(
    name: str, mav: MAVLink, snap: VehicleSnapshot, datum: Datum, utc_epoch_us: int
) -> bytes:
    """The telemetry message ``name`` for this snapshot, as a frame with the next sequence
    (unsigned ODOMETRY is framed without a snapshot, ``odometry_frame_at``)."""
    return frame(mav, encode(name, mav, snap, datum, utc_epoch_us))


def encode(
    name: str, mav: MAVLink, snap: VehicleSnapshot, datum: Datum, utc_epoch_us: int
) -> MAVLink_message:
    """The telemetry message ``name`` for this snapshot."""
    usec = micros(snap.t_s) + snap.booted_us  # the autopilot's clock
    boot_ms = (usec // 1000) & 0xFFFFFFFF
    if name == "HEARTBEAT":
        return mav.heartbeat_encode(
            MAV.MAV_TYPE_SURFACE_BOAT,
            MAV.MAV_AUTOPILOT_ARDUPILOTMEGA,
            snap.base_mode,
            snap.custom_mode,
            snap.system_status,
        )
    if name == "SYS_STATUS":
        return mav.sys_status_encode(
            SENSORS,
            SENSORS,
            HEALTH,
            snap.load_permille,
            12600,
            -1,
            -1,
            0,
            min(snap.errors_comm, 65535),
            0,
            0,
            0,
            0,
        )
    vn, ve = ground_velocity(snap.psi_rad, snap.u_mps, snap.v_mps)
    if name == "GLOBAL_POSITION_INT":
        lat, lon = ned_to_geodetic(snap.north_m, snap.east_m, datum)
        return mav.global_position_int_encode(
            boot_ms,
            deg_e7(lat),
            deg_e7(lon),
            round(datum.alt_m * 1000.0),
            0,
            round(vn * 100.0),
            round(ve * 100.0),
            0,
            heading_cdeg(snap.psi_rad),
        )
    if name == "LOCAL_POSITION_NED":
        return mav.local_position_ned_encode(boot_ms, snap.north_m, snap.east_m, 0.0, vn, ve, 0.0)
    if name == "ATTITUDE":
        return mav.attitude_encode(boot_ms, 0.0, 0.0, wrap(snap.psi_rad), 0.0, 0.0, snap.r_radps)
    if name == "ODOMETRY":
        return mav.odometry_encode(
            usec,
            MAV.MAV_FRAME_LOCAL_NED,
            MAV.MAV_FRAME_BODY_FRD,
            snap.north_m,
            snap.east_m,
            0.0,
            yaw_quaternion(snap.psi_rad),
            snap.u_mps,
            snap.v_mps,
            0.0,
            0.0,
            0.0,
            snap.r_radps,
            NAN21,
            NAN21,
            0,
            MAV.MAV_ESTIMATOR_TYPE_AUTOPILOT,
            100,
        )
    if name == "RC_CHANNELS":
        # GCS_MAVLINK::send_rc_channels: each channel's radio_in (RC_Channels::get_radio_in),
        # the overrides as the last read took them; no receiver is fitted, so no valid
        # channels (get_valid_channel_count) and an unknown RSSI
        pwm = [*snap.rc_pwm[:18], *([0] * (18 - min(len(snap.rc_pwm), 18)))]
        return mav.rc_channels_encode(boot_ms, 0, *pwm, RSSI_UNKNOWN)
    if name == "VFR_HUD":
        speed = math.hypot(vn, ve)
        return mav.vfr_hud_encode(
            speed,
            speed,
            heading_cdeg(snap.psi_rad) // 100,
            round(abs(snap.throttle) * 100),
            datum.alt_m,
            0.0,
        )
    if name == "HOME_POSITION":
        lat, lon = ned_to_geodetic(snap.home_north_m, snap.home_east_m, datum)
        return mav.home_position_encode(
            deg_e7(lat),
            deg_e7(lon),
            round(datum.alt_m * 1000.0),
            snap.home_north_m,
            snap.home_east_m,
            0.0,
            (1.0, 0.0, 0.0, 0.0),
            0.0,
            0.0,
            0.0,
            usec,
        )
    if name == "GPS_GLOBAL_ORIGIN":
        return mav.gps_global_origin_encode(
            deg_e7(datum.lat_deg), deg_e7(datum.lon_deg), round(datum.alt_m * 1000.0), usec
        )
    if name == "MISSION_CURRENT":
        return mav.mission_current_encode(snap.mission_seq, snap.mission_total, snap.mission_state)
    if name == "SYSTEM_TIME":
        # UTC of the boot clock's millisecond: ArduPilot's is read a moment before and carries
        # the microseconds too (up to 1 ms more), which the companion's minimum takes away
        boot_utc_us = utc_epoch_us - snap.booted_us  # when it booted: every RTC agrees
        return mav.system_time_encode(boot_utc_us + (usec // 1000) * 1000, boot_ms)
    raise ValueError(f"not a telemetry message: {name}")
