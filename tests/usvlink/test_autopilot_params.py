"""The follower's judgement of its autopilot's parameters (pure)."""

from __future__ import annotations

import pytest

from sitl.autopilot.params import SPECS
from sitl.scenario import FLEET_PARAMETERS
from usvlink.companion.autopilot_params import AUDITED, channel_ranges, parameter_findings
from usvlink.mavlink.ardupilot import input_expo, sysid_is_gcs

COMPANION = 255


def firmware(**values: float) -> dict[str, float]:
    """The audited parameters at ArduPilot Rover's own defaults, ``values`` over them."""
    return {**{name: float(SPECS[name].default) for name in AUDITED}, **values}


def test_the_fleet_parameter_file_gives_no_finding() -> None:
    fleet = {**firmware(), **{k: float(v) for k, v in FLEET_PARAMETERS.items() if k in AUDITED}}
    assert parameter_findings(fleet, COMPANION) == []


def test_the_firmware_defaults_are_named_one_by_one() -> None:
    found = parameter_findings(firmware(), COMPANION)
    named = [f.split()[0] for f in found]
    # a boat with a steering servo at the default steer type: its steering is as sent
    assert named == ["RC_OVERRIDE_TIME", "RC1_DZ", "RC3_DZ", "MOT_SLEWRATE"]
    assert "RC_OVERRIDE_TIME 3 s" in found[0] and found[0].endswith("set 1")
    skid = parameter_findings(firmware(SERVO1_FUNCTION=73, SERVO3_FUNCTION=74), COMPANION)
    (steer,) = [f for f in skid if f.startswith("PILOT_STEER_TYPE")]
    assert "reversed whenever the surge force is negative (skid)" in steer
    assert steer.endswith("set 3")


@pytest.mark.parametrize(
    ("values", "expected"),
    [
        ({"MAV_GCS_SYSID": 250, "MAV_GCS_SYSID_HI": 0}, "no ground station's"),
        ({"RC_OVERRIDE_TIME": 0}, "overrides are off"),
        ({"RC_OVERRIDE_TIME": -1}, "never expires"),
        ({"PILOT_STEER_TYPE": 1}, "two paddles"),
        ({"PILOT_STEER_TYPE": 3}, "reversed whenever the surge force is negative (servo)"),
        (
            {"PILOT_STEER_TYPE": 0, "SERVO1_FUNCTION": 73, "SERVO3_FUNCTION": 74},
            "(skid) (Mode::get_pilot_input); set 3",
        ),
        ({"MOT_THR_MAX": 40}, "MOT_THR_MAX 40 %"),
        ({"MOT_THR_MIN": 10}, "a 1 % surge setpoint leaves as 10.9 %"),
        ({"MOT_THST_EXPO": 0.3}, "MOT_THST_EXPO 0.3: the throttle outputs undo"),
        (
            {
                "MOT_THST_ASYM": 2,
                "SERVO1_FUNCTION": 73,
                "SERVO3_FUNCTION": 74,
                "PILOT_STEER_TYPE": 3,
            },
            "astern outputs are 2 times the setpoint and reach full astern at 1/2",
        ),
        ({"MOT_THST_ASYM": 2}, None),  # a boat with a steering servo does not use it
        ({"MOT_REV_DELAY": 0.5}, "MOT_REV_DELAY 0.5 s"),
        ({"MANUAL_STR_EXPO": 0.35}, "10 % of full scale leaves as 6.74 %"),
        ({"MANUAL_STR_EXPO": 0.95}, None),  # input_expo leaves the steering as it is
        ({"FS_THR_ENABLE": 0}, "its last setpoint keeps driving the boat until the GCS"),
        ({"FS_THR_ENABLE": 2}, None),  # as 1 outside AUTO
        ({"RC_FS_TIMEOUT": 5}, "RC_FS_TIMEOUT 5 s: a dead companion's last setpoint"),
        ({"RC_FS_TIMEOUT": 5, "FS_THR_ENABLE": 0}, "FS_THR_ENABLE 0"),
    ],
)
def test_each_setting_that_changes_the_setpoints_is_found(
    values: dict[str, float], expected: str | None
) -> None:
    fleet = {k: float(v) for k, v in FLEET_PARAMETERS.items() if k in AUDITED}
    found = parameter_findings({**firmware(), **fleet, **values}, COMPANION)
    if expected is None:
        assert found == []
    else:
        assert len(found) == 1 and expected in found[0], found


def test_unread_unknown_or_not_finite_values_are_not_judged() -> None:
    assert parameter_findings({}, COMPANION) == []
    assert parameter_findings({"MOT_SLEWRATE": float("nan"), "NOT_OURS": 1.0}, COMPANION) == []
    # one half of the GCS range read: not judged until both are
    assert parameter_findings({"MAV_GCS_SYSID": 1.0}, COMPANION) == []
    # the steer type without the frame, or a frame set up another way: not judged
    assert parameter_findings({"PILOT_STEER_TYPE": 3.0}, COMPANION) == []
    other = {"PILOT_STEER_TYPE": 3.0, "SERVO1_FUNCTION": 33.0, "SERVO3_FUNCTION": 34.0}
    assert parameter_findings(other, COMPANION) == []


def test_gcs_ids_as_rover_reads_them() -> None:
    assert sysid_is_gcs(255, 255, 0)  # HI below: one id
    assert not sysid_is_gcs(254, 255, 0)
    assert sysid_is_gcs(250, 245, 255) and not sysid_is_gcs(244, 245, 255)


def test_the_steering_expo_is_ardupilots_input_expo() -> None:
    """``input_expo``: odd, 0 and the ends fixed, a flatter centre for e > 0, and no change
    from 0.95 on or at 0."""
    for e in (-0.5, 0.2, 0.35, 0.9):
        assert input_expo(0.0, e) == 0.0 and input_expo(1.0, e) == pytest.approx(1.0)
        assert input_expo(-0.3, e) == -input_expo(0.3, e)
        assert (input_expo(0.3, e) < 0.3) == (e > 0)
    assert input_expo(0.3, 0.0) == 0.3 and input_expo(0.3, 0.95) == 0.3
    assert input_expo(1.7, 0.35) == pytest.approx(1.0)  # constrained first


def test_the_channel_ranges_are_known_once_all_four_are_read() -> None:
    """Where a setpoint lands on RC3 and RC1 (``axis_to_pwm``) needs both channels' ranges:
    none until the last of the four is read, then as integers in RC3's, RC1's order."""
    read: dict[str, float] = {"RC3_MIN": 1100.0, "RC3_MAX": 1900.0, "RC1_MIN": 1000.0}
    assert channel_ranges(read) is None
    read["RC1_MAX"] = 2000.0
    ranges = channel_ranges(read)
    assert ranges == (1100, 1900, 1000, 2000)
    assert ranges is not None and all(isinstance(x, int) for x in ranges)
