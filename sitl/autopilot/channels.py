"""How ArduPilot Rover reads a setpoint through its RC channels: pure, and compiled into the
offline kernel, so the offline loop can apply exactly what the networked autopilot applies.

- ``axis_to_pwm`` (``usvlink.mavlink.ardupilot``, which the companion shares): a
  MANUAL_CONTROL axis onto a channel's PWM range (``GCS_MAVLINK::manual_override``, offset
  1000, scaler 2000; INT16_MAX releases the channel).
- ``rc_control_in``: the channel's input (``RC_Channel::pwm_to_angle_dz_trim``): constrained to
  its range, zero in the dead zone around trim, scaled with C's integer division.
- ``rc_norm_input_dz``: the channel's input in [-1, 1] (``RC_Channel::norm_input_dz``), which
  the two-paddle steer type reads instead.
- ``manual_pilot``: MANUAL's throttle and steering from the two readings
  (``Mode::get_pilot_input``, ``Mode::get_pilot_desired_steering_and_throttle``): the steer
  type's mixing and its reversal of the steering when the throttle is negative, then, on a
  skid-steering boat, the proportional reduction where |steering| + |throttle| exceeds full
  scale.
- ``slew_limited``: ``AP_MotorsUGV::get_slew_limited_throttle`` (``MOT_SLEWRATE``).
- ``motor_steering``: the steering the motors apply (``AP_MotorsUGV::output_regular`` reverses
  it again on a boat with a steering servo while the throttle is negative; the skid-steering
  mixer does not).
- ``skid_mix`` and ``skid_motors``: ``AP_MotorsUGV::output_skid_steering``'s mixer
  (``MOT_THST_ASYM``, ``MOT_STR_THR_MIX``) and the left and right motors it makes.
- ``scaled_throttle``: ``AP_MotorsUGV::get_scaled_throttle`` on each throttle output
  (``MOT_THR_MIN``, ``MOT_THST_EXPO``'s thrust curve).
- ``reverse_delayed``: ``AP_MotorsUGV::ReverseThrottle::output`` (``MOT_REV_DELAY``), a state
  of the loop.
- ``rover_applied``: a companion's force and moment commands (N, N m) as the hull receives them
  after the channels and MANUAL's mixing, at the motors' parameters the offline loop takes
  (the firmware's defaults; the slew, a state of the loop, apart).

Read in ArduPilot's ``Rover/mode.cpp`` and ``libraries/AR_Motors/AP_MotorsUGV.cpp`` (master,
2026). The frame is ArduPilot's: a skid-steering boat has the left and right throttle functions
(``SERVOn_FUNCTION`` 73 and 74, ``usvlink.mavlink.ardupilot.skid_steering``); otherwise it
steers with a servo (26) and one throttle (70), the firmware's defaults. The simulated hull
takes the steering as its yaw moment either way, with the sign the motors give it.
"""

from __future__ import annotations

import math

from usvlink._jit import jitable
from usvlink.mavlink.ardupilot import (
    STEER_DEFAULT,
    STEER_DIR_REVERSED_WHEN_REVERSING,
    STEER_TWO_PADDLES,
    axis_to_pwm,
)
from usvlink.mavlink.codec import axis_from_unit

#: What ``get_control_in`` returns at full deflection: centidegrees (SERVO_MAX), percent.
STEERING_HIGH = 4500
THROTTLE_HIGH = 100


@jitable
def rc_control_in(pwm: int, low: int, high: int, trim: int, dead_zone: int, full: int) -> int:
    """An RC channel's input as ArduPilot reads it: constrained to [low, high], 0 within
    ``dead_zone`` of ``trim``, else scaled to +-``full`` with integer division towards zero."""
    r = max(low, min(high, pwm))
    top = trim + dead_zone
    bottom = trim - dead_zone
    if r > top and high != top:
        num = full * (r - top)
        den = high - top
    elif r < bottom and bottom != low:
        num = full * (r - bottom)
        den = bottom - low
    else:
        return 0
    return int(math.copysign(abs(num) // den, num))


@jitable
def rc_norm_input_dz(pwm: int, low: int, high: int, trim: int, dead_zone: int) -> float:
    """``RC_Channel::norm_input_dz``: the PWM as [-1, 1] either side of the dead zone."""
    top = trim + dead_zone
    bottom = trim - dead_zone
    if pwm < bottom and bottom > low:
        ret = (pwm - bottom) / (bottom - low)
    elif pwm > top and high > top:
        ret = (pwm - top) / (high - top)
    else:
        ret = 0.0
    return max(-1.0, min(1.0, ret))


@jitable
def paddles(left: float, right: float) -> tuple[float, float]:
    """Two paddles' inputs in [-1, 1] as (throttle %, steering cd): the mean and the half
    difference."""
    return 0.5 * (left + right) * 100.0, (left - right) * 0.5 * 4500.0


@jitable
def reverses_steering(steer_type: int) -> bool:
    """The steer types whose steering is reversed with the throttle's sign."""
    return steer_type in (STEER_DEFAULT, STEER_DIR_REVERSED_WHEN_REVERSING)


@jitable
def manual_pilot(
    throttle_pct: float, steering_cd: float, steer_type: int, skid: bool
) -> tuple[float, float]:
    """MANUAL's (throttle %, steering cd) from the readings, before the slew: the default steer
    types reverse the steering when the throttle is negative (``Mode::get_pilot_input``), and a
    skid-steering boat scales both down by |steering| + |throttle| where that passes full scale
    (``Mode::get_pilot_desired_steering_and_throttle``)."""
    if reverses_steering(steer_type) and throttle_pct < 0.0:
        steering_cd = -steering_cd
    if skid:
        s = full_scale_sum(throttle_pct, steering_cd)
        if s > 1.0:
            steering_cd /= s
            throttle_pct /= s
    return throttle_pct, steering_cd


@jitable
def full_scale_sum(throttle_pct: float, steering_cd: float) -> float:
    """|throttle| + |steering|, each constrained to full scale: a skid-steering boat scales a
    pair back where this passes 1."""
    return abs(max(-1.0, min(1.0, steering_cd / STEERING_HIGH))) + abs(
        max(-1.0, min(1.0, throttle_pct * 0.01))
    )


@jitable
def motor_steering(throttle_pct: float, steering_cd: float, skid: bool) -> float:
    """The steering the motors apply to MANUAL's: ``AP_MotorsUGV::output_regular`` reverses it
    while the throttle is negative; the skid-steering mixer takes it as it is."""
    if not skid and throttle_pct < 0.0:
        return -steering_cd
    return steering_cd


@jitable
def slew_limited(throttle_pct: float, previous_pct: float, change_max_pct: float) -> float:
    """``AP_MotorsUGV::get_slew_limited_throttle``: within ``change_max_pct`` of the previous
    loop's throttle (``MOT_SLEWRATE`` x the loop's time step)."""
    return max(previous_pct - change_max_pct, min(previous_pct + change_max_pct, throttle_pct))


@jitable
def linear_interpolate(
    low_output: float, high_output: float, value: float, value_low: float, value_high: float
) -> float:
    """AP_Math's ``linear_interpolate``: ``low_output`` at or below ``value_low``,
    ``high_output`` at or above ``value_high``, on the line between them in between."""
    if value_low > value_high:
        value_low, value_high = value_high, value_low
        low_output, high_output = high_output, low_output
    if value <= value_low:
        return low_output
    if value >= value_high:
        return high_output
    return low_output + (value - value_low) / (value_high - value_low) * (high_output - low_output)


@jitable
def skid_mix(
    throttle_pct: float, steering_cd: float, asymmetry: float, steering_throttle_mix: float
) -> tuple[float, float]:
    """(throttle, steering) in [-1, 1] as ``AP_MotorsUGV::output_skid_steering`` mixes them
    before adding them into the left and right motors: each constrained to what the other
    leaves, and where together they pass full scale, both scaled back fairly at
    ``MOT_STR_THR_MIX`` 0.5, steering first above it, throttle first below.
    ``MOT_THST_ASYM`` (forward thrust over astern) narrows the range astern."""
    steering = max(-STEERING_HIGH, min(STEERING_HIGH, steering_cd)) / STEERING_HIGH
    throttle = throttle_pct / THROTTLE_HIGH
    asym = max(asymmetry, 1.0)
    lower = -1.0 / asym
    best = (1.0 + lower) * 0.5  # the throttle with the most steering
    steer_range = max(throttle, 0.0) - lower if throttle < best else 1.0 - best
    steering = max(-steer_range, min(steer_range, steering))
    throttle = max(lower, min(1.0, throttle))
    saturation = max(throttle + abs(steering), (throttle - abs(steering)) / lower)
    if saturation > 1.0:
        mix = max(0.0, min(1.0, steering_throttle_mix))
        fair = 1.0 / saturation
        if mix >= 0.5:
            steering *= linear_interpolate(fair, 1.0, mix, 0.5, 1.0)
            throttle = 1.0 - abs(steering) if throttle >= best else abs(steering) + lower
        else:
            throttle *= linear_interpolate(fair, 1.0, 0.5 - mix, 0.0, 0.5)
            sign = 1.0 if steering > 0.0 else -1.0
            steering = (1.0 - throttle if throttle >= best else throttle - lower) * sign
    return throttle, steering


@jitable
def skid_motors(throttle: float, steering: float, asymmetry: float) -> tuple[float, float]:
    """The left and right motors in [-1, 1] from ``skid_mix``'s pair, astern scaled up by
    ``MOT_THST_ASYM``."""
    asym = max(asymmetry, 1.0)
    left = throttle + steering
    right = throttle - steering
    return (left * asym if left < 0.0 else left), (right * asym if right < 0.0 else right)


@jitable
def scaled_throttle(throttle_pct: float, throttle_min_pct: float, expo: float) -> float:
    """``AP_MotorsUGV::get_scaled_throttle``: a throttle output (%) lifted to start at
    ``MOT_THR_MIN`` either side of zero, then bent by the inverse of ``MOT_THST_EXPO``'s thrust
    curve (0: linear; outside [-1, 1] ignored), as the firmware does to linearise a thruster."""
    if throttle_pct == 0.0:
        return throttle_pct
    if throttle_min_pct > 0.0:
        rest = (100.0 - throttle_min_pct) * 0.01
        if throttle_pct < 0.0:
            throttle_pct = -throttle_min_pct + throttle_pct * rest
        else:
            throttle_pct = throttle_min_pct + throttle_pct * rest
    if expo == 0.0 or expo > 1.0 or expo < -1.0:
        return throttle_pct
    sign = -1.0 if throttle_pct < 0.0 else 1.0
    pct = max(-100.0, min(100.0, throttle_pct)) * 0.01
    root = math.sqrt(max(0.0, (1.0 - expo) * (1.0 - expo) + 4.0 * expo * abs(pct)))
    # within full scale, as the output's PWM is (the last bit of the root can pass it)
    return sign * min(100.0, 100.0 * ((expo - 1.0) + root) / (2.0 * expo))


@jitable
def reverse_delayed(
    throttle: float, last_throttle: float, last_output_s: float, now_s: float, delay_s: float
) -> tuple[float, float, float]:
    """``AP_MotorsUGV::ReverseThrottle::output`` (``MOT_REV_DELAY``) at one main-loop tick:
    (the output, the last throttle passed, when). A throttle of the other sign than the last
    one passed is held at zero until ``delay_s`` after that one; zero passes, and is not
    remembered."""
    if throttle == 0.0:
        return throttle, last_throttle, last_output_s
    if throttle * last_throttle < 0.0 and now_s - last_output_s < delay_s:
        return 0.0, last_throttle, last_output_s
    return throttle, throttle, now_s


@jitable
def rover_applied(
    surge_n: float,
    yaw_nm: float,
    surge_limit_n: float,
    yaw_limit_nm: float,
    throttle_channel: tuple[int, int, int, int],
    steering_channel: tuple[int, int, int, int],
    steer_type: int,
    skid: bool,
) -> tuple[float, float]:
    """A companion's surge force and yaw moment commands (clipped to their limits), sent as
    MANUAL_CONTROL axes, read by Rover's throttle (RC3) and steering (RC1) channels, each
    (min, max, trim, dead zone), and mixed as MANUAL and the motors of the frame (``skid``) mix
    them: what the hull then gets."""
    t_low, t_high, t_trim, t_dz = throttle_channel
    s_low, s_high, s_trim, s_dz = steering_channel
    t_pwm = axis_to_pwm(axis_from_unit(surge_n / surge_limit_n), t_low, t_high)
    s_pwm = axis_to_pwm(axis_from_unit(yaw_nm / yaw_limit_nm), s_low, s_high)
    if steer_type == STEER_TWO_PADDLES:
        throttle, steering = paddles(
            rc_norm_input_dz(s_pwm, s_low, s_high, s_trim, s_dz),
            rc_norm_input_dz(t_pwm, t_low, t_high, t_trim, t_dz),
        )
    else:
        throttle = float(rc_control_in(t_pwm, t_low, t_high, t_trim, t_dz, THROTTLE_HIGH))
        steering = float(rc_control_in(s_pwm, s_low, s_high, s_trim, s_dz, STEERING_HIGH))
    throttle, steering = manual_pilot(throttle, steering, steer_type, skid)
    steering = motor_steering(throttle, steering, skid)
    if skid:
        # the firmware's MOT_THST_ASYM 1 and MOT_STR_THR_MIX 0.5 (sitl.offline.rover_channels
        # refuses others); with them the motors' own sum and difference give the pair back
        t, s = skid_mix(throttle, steering, 1.0, 0.5)
        return t * surge_limit_n, s * yaw_limit_nm
    # in the autopilot's order (``Autopilot.actuator_commands``: the reading over its full
    # scale, then times the limit): reading * limit / full differs in the last bit for 2112 of
    # the 9001 steering readings, and the offline loop then drifts from the networked one
    return (throttle / THROTTLE_HIGH) * surge_limit_n, (steering / STEERING_HIGH) * yaw_limit_nm
