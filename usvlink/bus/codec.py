"""The fleet's Zenoh payloads: typed messages and their one codec.

Wire format version 2, little-endian, every payload starting with a 4-byte header
``b"UV" + version (u8) + kind (u8)``:

- kind 1, VesselState: header, vessel_id u16, seq u32, stamp_s f64, north_m f64, east_m f64
  (fleet frame), lat_deg f64, lon_deg f64, psi_rad f64, u_mps f32, v_mps f32, r_radps f32.
  70 bytes.
- kind 2, ObstacleReport: header, vessel_id u16, seq u32, stamp_s f64, count u16, then count
  times (obstacle_id u16, north_m f64, east_m f64, radius_m f32, range_m f32, bearing_rad f32).
- kind 3, LockstepTick (simulation only, ``sitl --lockstep``): header, vessel_id u16 (0 from
  the simulator), t_s f64. The simulator's says it has published everything due up to t_s;
  a companion's says it has done everything it does for its telemetry sample at t_s.

``stamp_s`` is UTC, seconds since the Unix epoch: the instant of the sample or detection on
the sender's autopilot's clock, turned into UTC with that autopilot's offset
(``usvlink.companion.fleettime``). Version 1 stamped it on the sender's telemetry clock, which
only vessels whose autopilots booted together share. A lockstep tick's ``t_s`` is the
simulator's time.

Diagnostics are plain UTF-8 JSON of an object, no header (for people, the dashboard and any
JSON tool).

Every payload is put with a Zenoh encoding that names its schema and version, so a reader that
does not import this module can dispatch on it: ``STATE_ENCODING``, ``OBSTACLES_ENCODING``,
``DIAG_ENCODING`` (``application/octet-stream;usvlink.VesselState/2`` and so on).
docs/fleet.md gives the layouts for a reader in another language.

``decode_*`` raise ``PayloadError`` on anything else (wrong length, header, version, kind,
non-finite numbers, JSON that is not an object); callers count and drop such payloads.
"""

from __future__ import annotations

import json
import math
import struct
from typing import Any, NamedTuple

from usvlink.errors import UsvlinkError

MAGIC = b"UV"
VERSION = 2
KIND_STATE = 1
KIND_OBSTACLES = 2
KIND_TICK = 3

#: Zenoh encodings: a MIME type, then the schema and its version.
STATE_ENCODING = f"application/octet-stream;usvlink.VesselState/{VERSION}"
OBSTACLES_ENCODING = f"application/octet-stream;usvlink.ObstacleReport/{VERSION}"
TICK_ENCODING = f"application/octet-stream;usvlink.LockstepTick/{VERSION}"
DIAG_ENCODING = "application/json;usvlink.Diagnostics/1"

_HEADER = struct.Struct("<2sBB")
_STATE = struct.Struct("<2sBBHIdddddd3f")
_OBS_HEAD = struct.Struct("<2sBBHIdH")
_OBS_ITEM = struct.Struct("<Hdd3f")
_TICK = struct.Struct("<2sBBHd")
MAX_OBSTACLES = 1024


class PayloadError(UsvlinkError):
    """A bus payload that does not decode."""


class VesselState(NamedTuple):
    vessel_id: int
    seq: int
    stamp_s: float
    north_m: float
    east_m: float
    lat_deg: float
    lon_deg: float
    psi_rad: float
    u_mps: float
    v_mps: float
    r_radps: float


class Detection(NamedTuple):
    obstacle_id: int
    north_m: float
    east_m: float
    radius_m: float
    range_m: float
    bearing_rad: float


class ObstacleReport(NamedTuple):
    vessel_id: int
    seq: int
    stamp_s: float
    detections: tuple[Detection, ...]


def encode_state(s: VesselState) -> bytes:
    return _STATE.pack(
        MAGIC,
        VERSION,
        KIND_STATE,
        s.vessel_id,
        s.seq & 0xFFFFFFFF,
        s.stamp_s,
        s.north_m,
        s.east_m,
        s.lat_deg,
        s.lon_deg,
        s.psi_rad,
        s.u_mps,
        s.v_mps,
        s.r_radps,
    )


def _check_header(data: bytes, kind: int) -> None:
    if len(data) < _HEADER.size:
        raise PayloadError(f"{len(data)} bytes: too short for a header")
    magic, version, got = _HEADER.unpack_from(data)
    if magic != MAGIC:
        raise PayloadError(f"bad magic {magic!r}")
    if version != VERSION:
        raise PayloadError(f"unsupported version {version}")
    if got != kind:
        raise PayloadError(f"kind {got}, expected {kind}")


def _finite(values: tuple[Any, ...]) -> None:
    if not all(math.isfinite(v) for v in values if isinstance(v, float)):
        raise PayloadError("non-finite number")


def _fixed_fields(data: bytes, kind: int, layout: struct.Struct, what: str) -> tuple[Any, ...]:
    """The fields after the header of a fixed-size payload, all finite."""
    _check_header(data, kind)
    if len(data) != layout.size:
        raise PayloadError(f"{what} of {len(data)} bytes, expected {layout.size}")
    fields = layout.unpack(data)[3:]
    _finite(fields)
    return fields


def decode_state(data: bytes) -> VesselState:
    return VesselState(*_fixed_fields(data, KIND_STATE, _STATE, "state"))


class LockstepTick(NamedTuple):
    """Lockstep's progress marker: who (0: the simulator) is done up to which simulated time."""

    vessel_id: int
    t_s: float


def encode_tick(tick: LockstepTick) -> bytes:
    return _TICK.pack(MAGIC, VERSION, KIND_TICK, tick.vessel_id, tick.t_s)


def decode_tick(data: bytes) -> LockstepTick:
    return LockstepTick(*_fixed_fields(data, KIND_TICK, _TICK, "tick"))


def encode_obstacles(r: ObstacleReport) -> bytes:
    parts = [
        _OBS_HEAD.pack(
            MAGIC,
            VERSION,
            KIND_OBSTACLES,
            r.vessel_id,
            r.seq & 0xFFFFFFFF,
            r.stamp_s,
            len(r.detections),
        )
    ]
    parts.extend(_OBS_ITEM.pack(*d) for d in r.detections)
    return b"".join(parts)


def decode_obstacles(data: bytes) -> ObstacleReport:
    _check_header(data, KIND_OBSTACLES)
    if len(data) < _OBS_HEAD.size:
        raise PayloadError("obstacle report too short")
    _, _, _, vessel_id, seq, stamp, count = _OBS_HEAD.unpack_from(data)
    if count > MAX_OBSTACLES or len(data) != _OBS_HEAD.size + count * _OBS_ITEM.size:
        raise PayloadError(f"obstacle report of {len(data)} bytes does not hold {count} items")
    items = tuple(
        Detection(*_OBS_ITEM.unpack_from(data, _OBS_HEAD.size + k * _OBS_ITEM.size))
        for k in range(count)
    )
    _finite((stamp, *(v for d in items for v in d)))
    return ObstacleReport(vessel_id, seq, stamp, items)


def encode_diag(diag: dict[str, Any]) -> bytes:
    """Plain JSON (no NaN or infinity: not JSON)."""
    return json.dumps(diag, separators=(",", ":"), allow_nan=False).encode()


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not JSON")


def _finite_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):  # 1e999 parses to infinity
        raise ValueError(f"{text} is not a finite number")
    return value


def decode_diag(data: bytes) -> dict[str, Any]:
    """A diagnostics object; NaN, infinities and numbers beyond a double are refused, as the
    binary payloads refuse non-finite numbers."""
    try:
        value = json.loads(data.decode(), parse_constant=_no_constant, parse_float=_finite_float)
    except (UnicodeDecodeError, ValueError) as exc:
        raise PayloadError(f"diagnostics are not JSON: {exc}") from exc
    if not isinstance(value, dict):
        raise PayloadError("diagnostics must be a JSON object")
    return value
