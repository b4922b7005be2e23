"""Zenoh payload codec (round trips, malformed input), key expressions, the radio model."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from usvlink.bus import keys
from usvlink.bus.codec import (
    Detection,
    LockstepTick,
    ObstacleReport,
    PayloadError,
    VesselState,
    decode_diag,
    decode_obstacles,
    decode_state,
    decode_tick,
    encode_diag,
    encode_obstacles,
    encode_state,
    encode_tick,
)

finite = st.floats(-1e6, 1e6, allow_nan=False)
f32 = st.floats(-1e3, 1e3, allow_nan=False, width=32)


@given(
    vid=st.integers(0, 65535),
    seq=st.integers(0, 2**32 - 1),
    t=finite,
    n=finite,
    e=finite,
    lat=st.floats(-90, 90),
    lon=st.floats(-180, 180),
    psi=finite,
    u=f32,
    v=f32,
    r=f32,
)
def test_state_round_trip(
    vid: int,
    seq: int,
    t: float,
    n: float,
    e: float,
    lat: float,
    lon: float,
    psi: float,
    u: float,
    v: float,
    r: float,
) -> None:
    msg = VesselState(vid, seq, t, n, e, lat, lon, psi, u, v, r)
    assert decode_state(encode_state(msg)) == msg


@given(st.lists(st.tuples(st.integers(0, 65535), finite, finite, f32, f32, f32), max_size=20))
def test_obstacle_report_round_trip(
    items: list[tuple[int, float, float, float, float, float]],
) -> None:
    report = ObstacleReport(3, 7, 12.5, tuple(Detection(*i) for i in items))
    assert decode_obstacles(encode_obstacles(report)) == report


def test_diag_round_trip() -> None:
    diag = {"vessel": 1, "link": "OK", "errors": [0.1, -0.2], "nested": {"a": None}}
    assert decode_diag(encode_diag(diag)) == diag


GOOD = encode_state(VesselState(1, 2, 3.0, 4.0, 5.0, 63.0, 10.0, 0.5, 0.2, 0.0, 0.01))


@pytest.mark.parametrize(
    ("payload", "reason"),
    [
        (b"", "too short"),
        (b"XX\x01\x01" + GOOD[4:], "bad magic"),
        (GOOD[:2] + b"\x01" + GOOD[3:], "unsupported version 1"),  # stamps not UTC
        (GOOD[:2] + b"\x03" + GOOD[3:], "unsupported version"),
        (GOOD[:3] + b"\x02" + GOOD[4:], "kind 2"),
        (GOOD[:-1], "bytes, expected"),
        (GOOD + b"\x00", "bytes, expected"),
        (encode_state(VesselState(1, 2, math.nan, 0, 0, 0, 0, 0, 0, 0, 0)), "non-finite"),
    ],
)
def test_malformed_state_is_refused(payload: bytes, reason: str) -> None:
    with pytest.raises(PayloadError, match=reason):
        decode_state(payload)


def test_malformed_obstacles_and_diag_are_refused() -> None:
    good = encode_obstacles(ObstacleReport(1, 1, 1.0, (Detection(1, 2.0, 3.0, 0.0, 4.0, 0.1),)))
    with pytest.raises(PayloadError):
        decode_obstacles(good[:-3])
    with pytest.raises(PayloadError):
        decode_obstacles(GOOD)
    with pytest.raises(PayloadError):
        decode_diag(b"{not json")
    with pytest.raises(PayloadError):
        decode_diag(b"[1, 2]")
    for non_finite in (b'{"a": NaN}', b'{"a": 1e999}', b'{"a": -Infinity}'):
        with pytest.raises(PayloadError):
            decode_diag(non_finite)


@given(vid=st.integers(0, 65535), t=finite)
def test_lockstep_tick_round_trip(vid: int, t: float) -> None:
    assert decode_tick(encode_tick(LockstepTick(vid, t))) == LockstepTick(vid, t)


def test_malformed_ticks_are_refused() -> None:
    good = encode_tick(LockstepTick(2, 1.25))
    assert len(good) == 14
    for bad, reason in (
        (good[:-1], "13 bytes"),
        (encode_tick(LockstepTick(2, math.nan)), "non-finite"),
        (GOOD, "kind 1, expected 3"),
    ):
        with pytest.raises(PayloadError, match=reason):
            decode_tick(bad)


def test_keys() -> None:
    assert keys.state(3) == "usv/3/state"
    assert keys.heard(keys.radio_prefix(2), keys.state(0)) == "sim/radio/2/usv/0/state"
    assert keys.heard("", keys.state(0)) == "usv/0/state"
    assert keys.lockstep_done(3) == "sim/lockstep/3" and keys.LOCKSTEP_CLOCK == "sim/lockstep/clock"
    assert keys.vessel_of("sim/radio/2/usv/17/state") == 17
    assert keys.vessel_of("usv/4/alive") == 4
    assert keys.vessel_of("other/thing") is None
