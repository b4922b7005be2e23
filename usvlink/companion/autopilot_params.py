"""What a follower's companion needs of its autopilot's parameters, judged from their values
(pure: the companion asks for them with PARAM_REQUEST_READ and hands over what came back).

A follower drives its boat in MANUAL with MANUAL_CONTROL, which ArduPilot Rover takes as RC
overrides and reads through its RC channels and MANUAL's mixing, which depends on the frame: a
skid-steering boat, or one with a steering servo (``SERVO1_FUNCTION``, ``SERVO3_FUNCTION``;
docs/real-rover.md, "The parameter file" and "What reaches the thrusters"). Left at the
firmware's defaults, several parameters change what reaches the thrusters or whether anything
does. Each finding names the parameter, its value, what it does to the setpoints and the value
that avoids it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from usvlink.mavlink.ardupilot import (
    SERVO_GROUND_STEERING,
    STEER_DIR_UNCHANGED_WHEN_REVERSING,
    STEER_TWO_PADDLES,
    input_expo,
    skid_steering,
    sysid_is_gcs,
)

#: the parameters judged, in the order their findings are given
AUDITED = (
    "MAV_GCS_SYSID",
    "MAV_GCS_SYSID_HI",
    "RC_OVERRIDE_TIME",
    "RC1_DZ",
    "RC3_DZ",
    "MOT_SLEWRATE",
    "SERVO1_FUNCTION",
    "SERVO3_FUNCTION",
    "PILOT_STEER_TYPE",
    "MOT_THR_MAX",
    "MOT_THR_MIN",
    "MOT_THST_EXPO",
    "MOT_THST_ASYM",
    "MOT_REV_DELAY",
    "MANUAL_STR_EXPO",
    "FS_THR_ENABLE",
    "RC_FS_TIMEOUT",
)
#: the channels' ranges, which say where each setpoint lands (``axis_to_pwm``) when the
#: autopilot's RC_CHANNELS is read back (``usvlink.companion.readback``)
CHANNEL_RANGES = ("RC3_MIN", "RC3_MAX", "RC1_MIN", "RC1_MAX")
#: the longest an override should outlive its companion (s): the fleet's file sets 1
OVERRIDE_TIME_MAX_S = 1.0


def channel_ranges(values: Mapping[str, float]) -> tuple[int, int, int, int] | None:
    """``CHANNEL_RANGES`` as the integers ``axis_to_pwm`` takes, once all four are read;
    else None."""
    if not all(name in values for name in CHANNEL_RANGES):
        return None
    low3, high3, low1, high1 = (int(values[name]) for name in CHANNEL_RANGES)
    return low3, high3, low1, high1


def parameter_findings(values: Mapping[str, float], companion_sysid: int) -> list[str]:
    """What the parameters read so far do to a follower's setpoints; [] when nothing. A
    parameter not (yet) read, or not a finite number, is not judged."""
    v = {k: x for k, x in values.items() if k in AUDITED and math.isfinite(x)}
    found: list[str] = []
    if "MAV_GCS_SYSID" in v and "MAV_GCS_SYSID_HI" in v:
        low, high = v["MAV_GCS_SYSID"], v["MAV_GCS_SYSID_HI"]
        if not sysid_is_gcs(companion_sysid, low, high):
            found.append(
                f"MAV_GCS_SYSID {low:g} and MAV_GCS_SYSID_HI {high:g}: this companion's system "
                f"id {companion_sysid} is no ground station's, and Rover drops its setpoints "
                f"(GCS::sysid_is_gcs); set MAV_GCS_SYSID {companion_sysid}"
            )
    if "RC_OVERRIDE_TIME" in v:
        life = v["RC_OVERRIDE_TIME"]
        if life == 0.0:
            found.append("RC_OVERRIDE_TIME 0: overrides are off and no setpoint acts; set 1")
        elif life < 0.0:
            found.append(
                f"RC_OVERRIDE_TIME {life:g}: an override never expires, so the last setpoint "
                "of a companion that died drives the thrusters until a failsafe; set 1"
            )
        elif life > OVERRIDE_TIME_MAX_S:
            found.append(
                f"RC_OVERRIDE_TIME {life:g} s: the last setpoint of a companion that died "
                "drives the thrusters that long; set 1"
            )
    for channel in ("RC1_DZ", "RC3_DZ"):
        if v.get(channel, 0.0) > 0.0:
            axis = "steering" if channel == "RC1_DZ" else "throttle"
            found.append(
                f"{channel} {v[channel]:g} us: {axis} setpoints within that much of trim read "
                "as zero (RC_Channel::pwm_to_angle_dz_trim); set 0"
            )
    if v.get("MOT_SLEWRATE", 0.0) > 0.0:
        found.append(
            f"MOT_SLEWRATE {v['MOT_SLEWRATE']:g} %/s: the throttle moves no faster, so the "
            "surge force arrives late (AP_MotorsUGV::get_slew_limited_throttle); set 0"
        )
    frame = _frame(v)
    if "PILOT_STEER_TYPE" in v and frame is not None:
        kind = int(v["PILOT_STEER_TYPE"])
        # Mode::get_pilot_input reverses the steering of types 0 and 2 while the throttle is
        # negative; AP_MotorsUGV::output_regular reverses it again on a boat with a servo
        as_sent = STEER_DIR_UNCHANGED_WHEN_REVERSING
        reversed_ = kind != as_sent if frame == "skid" else kind in (STEER_TWO_PADDLES, as_sent)
        if kind == STEER_TWO_PADDLES:
            what = "the channels are read as two paddles and the setpoints mixed"
        elif reversed_:
            what = f"the yaw moment is reversed whenever the surge force is negative ({frame})"
        else:
            what = ""
        if what:
            want = as_sent if frame == "skid" else 0
            found.append(f"PILOT_STEER_TYPE {kind}: {what} (Mode::get_pilot_input); set {want}")
    if v.get("MOT_THR_MAX", 100.0) < 100.0:
        found.append(
            f"MOT_THR_MAX {v['MOT_THR_MAX']:g} %: the surge force is capped below the limit "
            "the controller assumes; set 100, or lower the vessel's max_surge_force_n"
        )
    found += _output_stage_findings(v, frame)
    found += _dead_companion_findings(v)
    return found


def _dead_companion_findings(v: Mapping[str, float]) -> list[str]:
    """How long a dead companion's last setpoint drives. With no RC receiver fitted the
    companion's setpoints are the boat's RC input, and a channel whose override expired keeps
    its last reading (``RC_Channel::update``): only the radio failsafe stops the thrust
    (``Rover::radio_failsafe_check``, ``Mode::get_pilot_input``), ``RC_FS_TIMEOUT`` after the
    setpoints stop. The companion keeps it clear by feeding setpoints at every sample
    (``usvlink.companion.rcfeed``)."""
    enable = v.get("FS_THR_ENABLE")
    if enable == 0.0:
        return [
            "FS_THR_ENABLE 0: if this companion dies, its last setpoint keeps driving the boat "
            "until the GCS failsafe acts, and for ever while a ground station heartbeats as a "
            "GCS (an expired override keeps its reading, RC_Channel::update); set 1"
        ]
    timeout = v.get("RC_FS_TIMEOUT", 0.0)
    if enable is not None and timeout > OVERRIDE_TIME_MAX_S:
        return [
            f"RC_FS_TIMEOUT {timeout:g} s: a dead companion's last setpoint keeps driving the "
            f"boat this long before the radio failsafe stops it; set {OVERRIDE_TIME_MAX_S:g}"
        ]
    return []


def _output_stage_findings(v: Mapping[str, float], frame: str | None) -> list[str]:
    """MANUAL's steering curve and the motors' output stage (``ModeManual::update``,
    ``AP_MotorsUGV::get_scaled_throttle``, ``output_skid_steering``, ``ReverseThrottle``).
    The controller's setpoints are forces: they reach the hull in proportion only while these
    undo what the thrusters really do, so each one set is named, with what it assumes of
    them."""
    found: list[str] = []
    low = v.get("MOT_THR_MIN", 0.0)
    if low > 0.0:
        found.append(
            f"MOT_THR_MIN {low:g} %: every throttle output starts there, so a 1 % surge "
            f"setpoint leaves as {low + (100.0 - low) * 0.01:.3g} % "
            "(AP_MotorsUGV::get_scaled_throttle); right only for thrusters with that dead "
            "band, else set 0"
        )
    expo = v.get("MOT_THST_EXPO", 0.0)
    if expo != 0.0:
        found.append(
            f"MOT_THST_EXPO {expo:g}: the throttle outputs undo that thrust curve "
            "(AP_MotorsUGV::get_scaled_throttle); right only for thrusters with it, else set 0"
        )
    asym = v.get("MOT_THST_ASYM", 1.0)
    if asym != 1.0 and frame == "skid":
        found.append(
            f"MOT_THST_ASYM {asym:g}: astern outputs are {asym:g} times the setpoint and "
            f"reach full astern at 1/{asym:g} of it (AP_MotorsUGV::output_skid_steering); "
            "right only for thrusters that much weaker astern, else set 1"
        )
    bend = v.get("MANUAL_STR_EXPO", 0.0)
    if bend != 0.0 and bend < 0.95:
        found.append(
            f"MANUAL_STR_EXPO {bend:g}: MANUAL bends the steering, so a yaw moment of 10 % of "
            f"full scale leaves as {100.0 * input_expo(0.1, bend):.3g} % (ModeManual::update); "
            "set 0"
        )
    delay = v.get("MOT_REV_DELAY", 0.0)
    if delay > 0.0:
        found.append(
            f"MOT_REV_DELAY {delay:g} s: a thruster changing direction gives nothing for that "
            "long (ReverseThrottle), and a follower's surge force changes sign often; set 0 "
            "unless the ESCs need it"
        )
    return found


def _frame(v: Mapping[str, float]) -> str | None:
    """ "skid" (the left and right throttles on outputs 1 and 3), "servo" (a steering servo on
    one of them), or None: not read, or set up another way."""
    if "SERVO1_FUNCTION" not in v or "SERVO3_FUNCTION" not in v:
        return None
    functions = (int(v["SERVO1_FUNCTION"]), int(v["SERVO3_FUNCTION"]))
    if skid_steering(functions):
        return "skid"
    if SERVO_GROUND_STEERING in functions:
        return "servo"
    return None
