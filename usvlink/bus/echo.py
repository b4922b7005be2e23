"""A bus sample as one JSON line, as ``usvlink bus echo`` prints it (like ``ros2 topic echo``):
pure, no sessions.

The payload is decoded by the schema its Zenoh encoding names (``usvlink.VesselState/2`` and
so on, ``usvlink.bus.codec``); a sample without one is decoded by its key's last part (state,
obstacles, diag), as a publisher of the first release sent it. What does not decode becomes a
line with ``error`` and the payload's size: nothing a publisher sends can stop the echo.
"""

from __future__ import annotations

import json
from typing import Any

from usvlink.bus.codec import (
    DIAG_ENCODING,
    OBSTACLES_ENCODING,
    STATE_ENCODING,
    PayloadError,
    decode_diag,
    decode_obstacles,
    decode_state,
)

#: the schema named after the MIME type's ';' -> the decoder of its payload
_SCHEMAS = {
    STATE_ENCODING: "state",
    OBSTACLES_ENCODING: "obstacles",
    DIAG_ENCODING: "diag",
}


def _kind(key: str, encoding: str) -> str | None:
    if encoding in _SCHEMAS:
        return _SCHEMAS[encoding]
    last = key.rsplit("/", 1)[-1]
    return last if last in ("state", "obstacles", "diag") else None


def decode_sample(key: str, encoding: str, payload: bytes) -> dict[str, Any]:
    """The sample's value as plain JSON types (a state's and a report's fields by name)."""
    kind = _kind(key, encoding)
    if kind == "state":
        return decode_state(payload)._asdict()
    if kind == "obstacles":
        report = decode_obstacles(payload)
        value = report._asdict()
        value["detections"] = [d._asdict() for d in report.detections]
        return value
    if kind == "diag":
        return decode_diag(payload)
    raise PayloadError(f"no decoder for encoding {encoding!r} on {key}")


def echo_line(key: str, encoding: str, payload: bytes) -> str:
    """One line of JSON: ``key``, ``encoding`` and ``value``, or ``error`` and ``bytes``."""
    line: dict[str, Any] = {"key": key, "encoding": encoding}
    try:
        line["value"] = decode_sample(key, encoding, payload)  # finite: the codec refuses others
    except PayloadError as exc:
        line.update(error=str(exc), bytes=len(payload))
    return json.dumps(line, separators=(",", ":"), allow_nan=False)
