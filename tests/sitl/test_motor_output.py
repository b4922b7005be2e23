"""MANUAL's motor output on a simulated skid-steering boat with the firmware's own MOT_SLEWRATE
and PILOT_STEER_TYPE, over real UDP with pymavlink as a ground station would drive it: what a
companion meets on a twin-thruster Rover boat whose parameters were left at their defaults."""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from mavhelpers import FAST_RATES, SitlProcess, arm_manual, connect, free_port_block, heartbeat_from

from sitl.autopilot.params import load_parm
from sitl.scenario import FLEET_PARAMETERS
from sitl.synthetic import line_fleet_toml

#: networked runs paced by the wall clock
pytestmark = pytest.mark.realtime

SYSID = 2  # the line's first follower, at rest with nobody driving it


@pytest.fixture(scope="module")
def boat(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    base = free_port_block(2)
    tmp = tmp_path_factory.mktemp("motors")
    scenario = tmp / "line.toml"
    rates = {**FAST_RATES, "VFR_HUD": 50.0}
    params = {
        "MOT_SLEWRATE": 100,
        "PILOT_STEER_TYPE": 0,
        "SERVO1_FUNCTION": 73,
        "SERVO3_FUNCTION": 74,
    }
    scenario.write_text(line_fleet_toml(2, base, "", rates, params=params))
    sim = SitlProcess(scenario, tmp / "run")
    try:
        conn = connect(base + 1)
        heartbeat_from(conn, SYSID, timeout_s=60.0)  # first start may compile the physics kernel
        arm_manual(conn, SYSID)
        yield conn
    finally:
        sim.stop()


def _drive_until(
    conn: Any, throttle: int, steering: int, done: Any, timeout_s: float
) -> list[tuple[float, Any]]:
    """Send MANUAL_CONTROL every 20 ms (wall) until ``done(samples)``; the samples: each
    VFR_HUD and ODOMETRY with the simulated time of the last ODOMETRY."""
    samples: list[tuple[float, Any]] = []
    t_sim = -1.0
    end = time.monotonic() + timeout_s
    next_send = 0.0
    while time.monotonic() < end:
        if time.monotonic() >= next_send:
            conn.mav.manual_control_send(SYSID, 0, steering, throttle, 0, 0)
            next_send = time.monotonic() + 0.02
        msg = conn.recv_match(type=["VFR_HUD", "ODOMETRY"], blocking=True, timeout=0.02)
        if msg is None or msg.get_srcSystem() != SYSID:
            continue
        if msg.get_type() == "ODOMETRY":
            t_sim = msg.time_usec * 1e-6
        if t_sim >= 0.0:
            samples.append((t_sim, msg))
            if done(samples):
                return samples
    raise AssertionError(f"not done within {timeout_s} s; last: {samples[-1:]}")


def _throttles(samples: list[tuple[float, Any]]) -> list[tuple[float, int]]:
    return [(t, m.throttle) for t, m in samples if m.get_type() == "VFR_HUD"]


def test_the_firmware_slew_ramps_the_throttle_over_a_second_and_reverses_the_steering_astern(
    boat: Any,
) -> None:
    """``MOT_SLEWRATE`` 100: full throttle asked for from rest arrives over about 1 s of
    simulated time, through the values between, not at once. Then astern with starboard
    steering, ``PILOT_STEER_TYPE`` 0 reverses the steering: the boat yaws to port."""

    def full(samples: list[tuple[float, Any]]) -> bool:
        return any(thr >= 99 for _, thr in _throttles(samples))

    ramp = _throttles(_drive_until(boat, 1000, 0, full, timeout_s=20.0))
    moving = [t for t, thr in ramp if thr > 0]
    at_full = [t for t, thr in ramp if thr >= 99]
    assert any(10 <= thr <= 90 for _, thr in ramp), ramp  # a ramp, not a step
    assert 0.85 <= at_full[0] - moving[0] <= 1.2, ramp

    def astern_and_turning(samples: list[tuple[float, Any]]) -> bool:
        odo = [m for _, m in samples if m.get_type() == "ODOMETRY"]
        return len(odo) > 0 and odo[-1].vx < -0.05 and abs(odo[-1].yawspeed) > 0.01

    turn = _drive_until(boat, -600, 500, astern_and_turning, timeout_s=30.0)
    last = [m for _, m in turn if m.get_type() == "ODOMETRY"][-1]
    assert last.yawspeed < 0.0  # starboard steering, astern: to port


def test_the_fleet_parameter_file_turns_the_slew_off() -> None:
    """The simulated fleet and the file for a real boat set the same: no slew. The steer type
    is the frame's (the simulated fleet steers with a servo and keeps the default)."""
    values = load_parm(Path(__file__).resolve().parents[2] / "configs" / "rover-boat.parm")
    assert FLEET_PARAMETERS["MOT_SLEWRATE"] == 0 and values["MOT_SLEWRATE"] == 0
    assert "PILOT_STEER_TYPE" not in FLEET_PARAMETERS and "PILOT_STEER_TYPE" not in values
