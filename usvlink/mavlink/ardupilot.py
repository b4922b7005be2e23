"""ArduPilot Rover's rules that the companion and the simulated autopilot both apply: who counts
as a ground station, what frame the servo functions make, the steer types, MANUAL's steering
expo, how a setpoint lands on an RC channel's PWM and how often the RC input, where a
companion's setpoints land, is read (pure)."""

from __future__ import annotations

from collections.abc import Iterable

from usvlink._jit import jitable
from usvlink.mavlink.codec import INT16_MAX

#: ``PILOT_STEER_TYPE`` (``Rover::PilotSteerType``)
STEER_DEFAULT = 0  # the steering reversed when the throttle is negative
STEER_TWO_PADDLES = 1  # left paddle on the steering channel, right on the throttle channel
STEER_DIR_REVERSED_WHEN_REVERSING = 2  # as the default
STEER_DIR_UNCHANGED_WHEN_REVERSING = 3  # the steering as read

#: ``Rover::scheduler_tasks``: ``SCHED_TASK(read_radio, 50, 200, 3)``, the task that reads the
#: RC input and with it MANUAL_CONTROL's and RC_CHANNELS_OVERRIDE's overrides (Hz)
READ_RADIO_HZ = 50

#: ``SERVOn_FUNCTION`` values (``SRV_Channel::Aux_servo_function_t``)
SERVO_GROUND_STEERING = 26
SERVO_THROTTLE = 70
SERVO_THROTTLE_LEFT = 73
SERVO_THROTTLE_RIGHT = 74


def sysid_is_gcs(sysid: int, gcs_sysid: float, gcs_sysid_hi: float) -> bool:
    """``GCS::sysid_is_gcs``: ``MAV_GCS_SYSID``, or the range up to ``MAV_GCS_SYSID_HI`` when
    that is not below it."""
    low, high = int(gcs_sysid), int(gcs_sysid_hi)
    return low <= sysid <= high if high >= low else sysid == low


def skid_steering(servo_functions: Iterable[int]) -> bool:
    """``AP_MotorsUGV::have_skid_steering``: the left and right throttles both assigned."""
    functions = set(servo_functions)
    return SERVO_THROTTLE_LEFT in functions and SERVO_THROTTLE_RIGHT in functions


@jitable
def axis_to_pwm(value: int, low: int, high: int) -> int:
    """``GCS_MAVLINK::manual_override``: a MANUAL_CONTROL axis (+-1000) onto a channel's PWM
    range ``RCn_MIN``..``RCn_MAX`` (offset 1000, scaler 2000, truncated as C converts to
    ``int16_t``); INT16_MAX releases the channel (0)."""
    if value == INT16_MAX:
        return 0
    return int(low + (high - low) * (value + 1000) / 2000.0)


@jitable
def input_expo(value: float, expo: float) -> float:
    """AP_Math's ``input_expo``, MANUAL's steering curve (``MANUAL_STR_EXPO``, in
    ``ModeManual::update``): ``value`` in [-1, 1] bent by (1 - e) x / (1 - e |x|); an exponent
    of 0.95 or more leaves it as it is."""
    x = max(-1.0, min(1.0, value))
    if expo < 0.95:
        return (1.0 - expo) * x / (1.0 - expo * abs(x))
    return x
