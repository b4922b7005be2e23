"""How ArduPilot Rover reads a setpoint through its RC channels: pure, and compiled into the
offline kernel, so the offline loop can apply exactly what the networked autopilot applies.

- ``axis_to_pwm``: a MANUAL_CONTROL axis onto a channel's PWM range
  (``GCS_MAVLINK::manual_override``, offset 1000, scaler 2000; INT16_MAX releases the channel).
- ``rc_control_in``: the channel's input (``RC_Channel::pwm_to_angle_dz_trim``): constrained to
  its range, zero in the dead zone around trim, scaled with C's integer division.
- ``rover_applied``: a companion's command (N or N m) as the hull receives it after both.
"""

from __future__ import annotations

import math

from usvlink._jit import jitable
from usvlink.mavlink.codec import INT16_MAX, axis_from_unit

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
def axis_to_pwm(value: int, low: int, high: int) -> int:
    """A MANUAL_CONTROL axis onto a channel's range; INT16_MAX releases the channel (0)."""
    if value == INT16_MAX:
        return 0
    return int(low + (high - low) * (value + 1000) / 2000.0)


@jitable
def rover_applied(
    command: float, limit: float, low: int, high: int, trim: int, dead_zone: int, full: int
) -> float:
    """A companion's force or moment command (clipped to +-``limit``), sent as a MANUAL_CONTROL
    axis and read by Rover's channel: what the hull then gets."""
    axis = axis_from_unit(command / limit)
    reading = rc_control_in(axis_to_pwm(axis, low, high), low, high, trim, dead_zone, full)
    # in the autopilot's order (``Autopilot.steering`` is the reading over its full scale, then
    # times the limit): reading * limit / full differs in the last bit for 2112 of the 9001
    # steering readings, and the offline loop then drifts from the networked one
    return (reading / full) * limit
