"""MAVLink scalings and parsing, the only place integer scalings and degrees appear.

Everything else in usvlink and sitl is SI and radians. Setpoints follow ArduPilot Rover:
MANUAL_CONTROL y = steering and z = throttle in [-1000, 1000]; RC_CHANNELS_OVERRIDE ch1 =
steering and ch3 = throttle in [1000, 2000] us with 1500 neutral. Positive steering turns to
starboard (positive yaw rate in NED); both scale linearly to the vessel's actuator limits.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterator
from dataclasses import dataclass
from enum import IntEnum
from typing import Any, NamedTuple

from pymavlink.dialects.v20 import ardupilotmega as mavlink2
from pymavlink.dialects.v20.ardupilotmega import MAVLink, MAVLink_message, x25crc

from usvlink._jit import jitable

MAV = mavlink2
INT16_MAX = 32767
UINT16_MAX = 65535
AXIS_FULL_SCALE = 1000
PWM_NEUTRAL_US = 1500
PWM_HALF_RANGE_US = 500


class RoverMode(IntEnum):
    """ArduPilot Rover custom_mode numbers (Rover/mode.h)."""

    MANUAL = 0
    ACRO = 1
    STEERING = 3
    HOLD = 4
    LOITER = 5
    FOLLOW = 6
    SIMPLE = 7
    DOCK = 8
    CIRCLE = 9
    AUTO = 10
    RTL = 11
    SMART_RTL = 12
    GUIDED = 15
    INITIALISING = 16


def mode_name(custom_mode: int) -> str:
    try:
        return RoverMode(custom_mode).name
    except ValueError:
        return f"MODE({custom_mode})"


def deg_e7(angle_deg: float) -> int:
    return round(angle_deg * 1e7)


def from_deg_e7(value: int) -> float:
    # a division, not value * 1e-7: it is correctly rounded, so a datum on the 1e-7 degree grid
    # comes back as the same float (634305000 * 1e-7 is 63.430499999999995, 1.3 nm south)
    return value / 1e7


def heading_cdeg(psi_rad: float) -> int:
    """GLOBAL_POSITION_INT.hdg: 0..35999 centidegrees from north."""
    return round(math.degrees(psi_rad) * 100.0) % 36000


def yaw_quaternion(psi_rad: float) -> tuple[float, float, float, float]:
    """(w, x, y, z) of a pure yaw rotation (roll = pitch = 0), NED to body FRD."""
    return (math.cos(0.5 * psi_rad), 0.0, 0.0, math.sin(0.5 * psi_rad))


def quaternion_yaw(q: tuple[float, float, float, float] | list[float]) -> float:
    w, x, y, z = q
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


@jitable
def axis_from_unit(value: float) -> int:
    """A normalised command in [-1, 1] as a MANUAL_CONTROL axis (clipped)."""
    return max(-AXIS_FULL_SCALE, min(AXIS_FULL_SCALE, round(value * AXIS_FULL_SCALE)))


def unit_from_axis(axis: int) -> float | None:
    """A MANUAL_CONTROL axis as [-1, 1]; None when invalid (INT16_MAX or out of range)."""
    if axis == INT16_MAX or not -AXIS_FULL_SCALE <= axis <= AXIS_FULL_SCALE:
        return None
    return axis / AXIS_FULL_SCALE


def unit_from_pwm(pwm_us: int) -> float | None:
    """An RC override channel as [-1, 1]; None when released/ignored or out of range."""
    if pwm_us in (0, UINT16_MAX) or not 1000 <= pwm_us <= 2000:
        return None
    return (pwm_us - PWM_NEUTRAL_US) / PWM_HALF_RANGE_US


def pwm_from_unit(value: float) -> int:
    return max(1000, min(2000, round(PWM_NEUTRAL_US + value * PWM_HALF_RANGE_US)))


_HEADER_V2 = struct.Struct("<BBBBBBBHB")
_CRC = struct.Struct("<H")


def frame(mav: MAVLink, msg: MAVLink_message) -> bytes:
    """Serialise a message with the sender's next sequence number (what ``mav.send`` does)."""
    data = msg.pack(mav)
    mav.seq = (mav.seq + 1) & 0xFF
    return bytes(data)


def frame_payload(mav: MAVLink, msg_id: int, crc_extra: int, payload: bytes) -> bytes:
    """A MAVLink 2 frame around an already packed payload: the hot-path twin of ``frame``.

    Same bytes as pymavlink's ``pack`` (trailing zeros stripped, X.25 CRC with crc_extra,
    unsigned), without building a message object; ``tests/test_mavlink_codec.py`` checks both
    agree.
    """
    plen = len(payload)
    while plen > 1 and payload[plen - 1] == 0:
        plen -= 1
    header = _HEADER_V2.pack(
        253, plen, 0, 0, mav.seq, mav.srcSystem, mav.srcComponent, msg_id & 0xFFFF, msg_id >> 16
    )
    mav.seq = (mav.seq + 1) & 0xFF
    body = header + payload[:plen]
    crc = x25crc(body[1:])
    crc.accumulate(bytes((crc_extra,)))
    return body + _CRC.pack(crc.crc)


_MANUAL_CONTROL = mavlink2.MAVLink_manual_control_message
_MC_FIELDS = _MANUAL_CONTROL.ordered_fieldnames
_MC_INDEX = {name: k for k, name in enumerate(_MC_FIELDS)}
_MC_SIZE = _MANUAL_CONTROL.unpacker.size


class ManualControl(NamedTuple):
    """The fields of MANUAL_CONTROL an autopilot uses, with the sender's ids."""

    src_system: int
    src_component: int
    target: int
    x: int
    y: int
    z: int
    r: int
    tag: int = 0  # aux1: which telemetry sample this answers (see latency_tag)


#: latency tags count milliseconds modulo this (below INT16_MAX, the "unused" aux value)
LATENCY_TAG_MODULUS = 30000
#: aux1 of a setpoint that answers no telemetry sample (the companion's stop)
NO_SAMPLE_TAG = LATENCY_TAG_MODULUS


def latency_tag(telemetry_t_s: float) -> int:
    """A companion puts this in MANUAL_CONTROL.aux1 (its extension bit left clear, so
    autopilots ignore the axis) to say which telemetry sample the setpoint answers: the
    sample's time in ms modulo 30000. The simulator uses it to measure loop latency."""
    return round(telemetry_t_s * 1000.0) % LATENCY_TAG_MODULUS


def decode_manual_control(datagram: bytes) -> ManualControl | None:
    """A datagram holding exactly one unsigned MAVLink 2 MANUAL_CONTROL frame, decoded fast.

    None for anything else (the caller then uses the full parser); a frame with a bad CRC is
    also None, so the full parser sees and counts it.
    """
    n = len(datagram)
    if n < 12 or datagram[0] != 253 or datagram[2] != 0:
        return None
    plen = datagram[1]
    if n != 12 + plen or plen > _MC_SIZE:
        return None
    if datagram[7] != _MANUAL_CONTROL.id or datagram[8] or datagram[9]:
        return None
    crc = x25crc(datagram[1 : 10 + plen])
    crc.accumulate(bytes((_MANUAL_CONTROL.crc_extra,)))
    if crc.crc != datagram[10 + plen] | (datagram[11 + plen] << 8):
        return None
    values = _MANUAL_CONTROL.unpacker.unpack(datagram[10 : 10 + plen].ljust(_MC_SIZE, b"\0"))
    i = _MC_INDEX
    return ManualControl(
        datagram[5],
        datagram[6],
        values[i["target"]],
        values[i["x"]],
        values[i["y"]],
        values[i["z"]],
        values[i["r"]],
        values[i["aux1"]],
    )


#: What ArduPilot takes unsigned from a link that signs (``GCS_Signing.cpp``).
ACCEPT_UNSIGNED = frozenset({int(MAV.MAVLINK_MSG_ID_RADIO_STATUS), int(MAV.MAVLINK_MSG_ID_RADIO)})


def accept_unsigned(_mav: Any, msg_id: int) -> bool:
    return msg_id in ACCEPT_UNSIGNED


@dataclass
class ParseStats:
    """What a receiver counted: messages decoded and bytes or frames dropped."""

    messages: int = 0
    bad_frames: int = 0  # bad CRC, bad prefix, truncated, refused signature
    unknown_ids: int = 0
    datagrams: int = 0
    replays: int = 0  # signed frames whose timestamp was not newer than their stream's


class _VerifyingMAVLink(MAVLink):
    """pymavlink's parser, with a stream's timestamp advanced only by a frame whose signature
    is good (as ArduPilot's ``mavlink_signature_check`` does: pymavlink advances it first, so
    one forged frame with a future timestamp would lock the real sender out), and replays
    counted apart."""

    def __init__(self, stats: ParseStats) -> None:
        super().__init__(None)
        self._stats = stats

    def check_signature(self, msgbuf: bytearray, srcSystem: int, srcComponent: int) -> bool:
        streams = self.signing.stream_timestamps
        stream = (msgbuf[-13], srcSystem, srcComponent)
        before = streams.get(stream)
        tlow, thigh = self.mav_sign_unpacker.unpack(msgbuf[-12:-6])
        ok = bool(super().check_signature(msgbuf, srcSystem, srcComponent))
        if not ok:
            if before is None:
                streams.pop(stream, None)
            else:
                streams[stream] = before
                if tlow + (thigh << 32) <= before:
                    self._stats.replays += 1
        return ok


class DatagramParser:
    """Parses one UDP datagram at a time; junk never leaks into the next datagram.

    pymavlink's robust mode turns bad CRCs and junk into ``MAVLink_bad_data``; those and
    messages with unknown ids are counted and dropped. A frame cut short at the end of a
    datagram is dropped with the parser's buffer.
    """

    def __init__(self, signing_key: bytes | None = None) -> None:
        """``signing_key``: refuse what is not signed with it (ArduPilot's exceptions apart)."""
        self.stats = ParseStats()
        self._mav = _VerifyingMAVLink(self.stats)
        self._mav.robust_parsing = True
        self.signing_key = signing_key
        if signing_key is not None:
            self._mav.signing.secret_key = signing_key
            self._mav.signing.allow_unsigned_callback = accept_unsigned

    @property
    def signing(self) -> Any:
        """pymavlink's signing state: good, bad and unsigned counts."""
        return self._mav.signing

    def _reset(self) -> None:
        m = self._mav
        m.buf = bytearray()
        m.buf_index = 0
        m.expected_length = MAV.HEADER_LEN_V1 + 2
        m.have_prefix_error = False

    def parse(self, datagram: bytes) -> Iterator[MAVLink_message]:
        self.stats.datagrams += 1
        try:
            messages = self._mav.parse_buffer(datagram) or []
        except Exception:
            messages = []
            self.stats.bad_frames += 1
        for msg in messages:
            if isinstance(msg, MAV.MAVLink_bad_data):
                self.stats.bad_frames += 1
            elif isinstance(msg, MAV.MAVLink_unknown):
                self.stats.unknown_ids += 1
            else:
                self.stats.messages += 1
                yield msg
        if self._mav.buf_len() > 0:
            self.stats.bad_frames += 1
        self._reset()
