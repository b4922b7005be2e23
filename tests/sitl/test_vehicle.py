"""The simulated autopilot as a pure state machine: modes, arming, setpoints, failsafe, acks.

Messages are real MAVLink 2 frames from pymavlink, parsed back, and handed to the vehicle with a
simulated time; nothing here opens a socket or reads a clock.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import pytest

from sitl.autopilot.channels import (
    rc_control_in,
    reverse_delayed,
    scaled_throttle,
    skid_mix,
    skid_motors,
)
from sitl.autopilot.rcin import RC_INPUT_ON_ARRIVAL, RC_INPUT_SCHEDULED, read_radio_step
from sitl.autopilot.vehicle import (
    FAILSAFE_GCS,
    Ack,
    Autopilot,
    AutopilotConfig,
    FtpNak,
    OutputSource,
    ParamValue,
    SendOnce,
    SendVersion,
    SetInterval,
    StatusText,
)
from sitl.scenario import FLEET_PARAMETERS
from usvlink.mavlink.codec import MAV, DatagramParser, RoverMode

SYSID = 2
#: the simulated fleet's parameter file (GCS ids 245-255 only, no dead zone, GCS failsafe on);
#: each override read as it is handled, which the tests of the mixing take for granted (when
#: Rover reads them is tested apart, with ``rover``)
CONFIG = AutopilotConfig(
    sysid=SYSID,
    max_surge_force_n=500.0,
    max_yaw_moment_nm=100.0,
    has_path=False,
    params=tuple(FLEET_PARAMETERS.items()),
    rc_input=RC_INPUT_ON_ARRIVAL,
)


def with_params(**values: float) -> AutopilotConfig:
    """The fleet's parameter file with ``values`` over it; ``firmware=1``: ArduPilot's own
    defaults instead."""
    base = {} if values.pop("firmware", 0) else dict(FLEET_PARAMETERS)
    return dataclasses.replace(CONFIG, params=tuple({**base, **values}.items()))


def frame(build: Callable[[Any], Any], sysid: int = 255, compid: int = 190) -> Any:
    """A message as it arrives: packed by pymavlink with a sender, parsed back."""
    mav = MAV.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    (msg,) = DatagramParser().parse(build(mav).pack(mav))
    return msg


def command(cmd: int, *params: float, target: int = SYSID, **sender: int) -> Any:
    p = [*params, *([0.0] * (7 - len(params)))]
    return frame(lambda m: m.command_long_encode(target, 1, cmd, 0, *p), **sender)


def arm_manual(ap: Autopilot, t_s: float = 0.0) -> None:
    ap.handle(command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1), t_s)
    ap.handle(command(MAV.MAV_CMD_DO_SET_MODE, MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0), t_s)


def manual(z: int, y: int, target: int = SYSID, **sender: int) -> Any:
    return frame(lambda m: m.manual_control_encode(target, 0, y, z, 0, 0), **sender)


def test_starts_disarmed_in_hold() -> None:
    ap = Autopilot(CONFIG)
    assert (ap.mode, ap.armed, ap.actuator_commands()) == (RoverMode.HOLD, False, (0.0, 0.0))
    assert ap.system_status() == MAV.MAV_STATE_STANDBY


def test_arm_and_mode_are_acked_to_the_sender() -> None:
    ap = Autopilot(CONFIG)
    out = ap.handle(command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1), 0.0)
    assert out[0] == Ack(MAV.MAV_CMD_COMPONENT_ARM_DISARM, MAV.MAV_RESULT_ACCEPTED, 255, 190)
    assert isinstance(out[1], StatusText) and out[1].text == "Armed"
    out = ap.handle(command(MAV.MAV_CMD_DO_SET_MODE, MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0), 0)
    assert isinstance(out[0], Ack) and out[0].result == MAV.MAV_RESULT_ACCEPTED
    assert ap.mode == RoverMode.MANUAL and ap.armed
    assert ap.base_mode() & MAV.MAV_MODE_FLAG_SAFETY_ARMED


def test_auto_is_denied_without_a_mission_and_unknown_commands_unsupported() -> None:
    ap = Autopilot(CONFIG)
    out = ap.handle(command(MAV.MAV_CMD_DO_SET_MODE, MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 10), 0)
    assert isinstance(out[0], Ack) and out[0].result == MAV.MAV_RESULT_DENIED
    (ack,) = ap.handle(command(MAV.MAV_CMD_NAV_TAKEOFF), 0.0)
    assert isinstance(ack, Ack) and ack.result == MAV.MAV_RESULT_UNSUPPORTED


def rc(*channels: int, **sender: int) -> Any:
    chans = [*channels, *([65535] * (8 - len(channels)))]
    return frame(lambda m: m.rc_channels_override_encode(SYSID, 1, *chans), **sender)


def heartbeat(**sender: int) -> Any:
    return frame(lambda m: m.heartbeat_encode(6, 8, 0, 0, 4), **sender)


def texts(actions: list[Any]) -> list[str]:
    return [a.text for a in actions if isinstance(a, StatusText)]


def test_channels_read_as_ardupilot_reads_them() -> None:
    # RC_Channel::pwm_to_angle_dz_trim: constrained, dead zone around trim, C integer division
    assert rc_control_in(1700, 1100, 1900, 1500, 0, 100) == 50
    assert rc_control_in(2000, 1100, 1900, 1500, 0, 100) == 100  # constrained to RC_MAX
    assert rc_control_in(1520, 1100, 1900, 1500, 30, 100) == 0  # in the dead zone
    assert rc_control_in(1540, 1100, 1900, 1500, 30, 100) == 2  # 1000 / 370, truncated
    assert rc_control_in(1460, 1100, 1900, 1500, 30, 100) == -2  # towards zero, not floor
    assert rc_control_in(1499, 1100, 1900, 1500, 0, 4500) == -11  # 4500 / 400 = 11.25


def test_manual_control_scales_to_the_actuator_limits() -> None:
    ap = Autopilot(CONFIG)
    arm_manual(ap)
    assert ap.handle(manual(z=500, y=-500), 0.1) == []
    # z 500 -> 1700 us -> 50 % throttle; y -500 -> 1300 us -> half port
    assert ap.actuator_commands() == pytest.approx((250.0, -50.0))
    ap.handle(rc(1500, 65535, 2000), 0.2)  # ch3 beyond RC3_MAX reads full
    assert ap.actuator_commands() == pytest.approx((500.0, 0.0))


def test_a_skid_steering_boat_scales_a_pair_beyond_full_scale_back() -> None:
    """``Mode::get_pilot_desired_steering_and_throttle``: with a thruster each side, throttle
    and steering share full scale; where |throttle| + |steering| passes it, both are divided by
    that sum."""
    ap = Autopilot(with_params(SERVO1_FUNCTION=73, SERVO3_FUNCTION=74))
    arm_manual(ap)
    ap.handle(manual(z=500, y=-1000), 0.1)  # 50 % and full port: 1.5 of full scale
    assert ap.actuator_commands() == pytest.approx((250.0 / 1.5, -100.0 / 1.5))
    ap.handle(rc(1750, 65535, 2000), 0.2)  # full throttle, steering 2812 cd
    total = 1.0 + 2812 / 4500
    assert ap.actuator_commands() == pytest.approx((500.0 / total, 100.0 * 2812 / 4500 / total))
    ap.handle(manual(z=500, y=-500), 0.3)  # 1.0 of full scale: as read
    assert ap.actuator_commands() == pytest.approx((250.0, -50.0))
    assert ap.counters["setpoints_scaled_back"] == 2  # what summary.json counts per autopilot


@pytest.mark.parametrize(
    ("skid", "steer_type", "reversed_"),
    [(True, 0, True), (True, 2, True), (True, 3, False), (False, 0, False), (False, 3, True)],
)
def test_the_frame_and_steer_type_decide_the_steering_when_reversing(
    skid: bool, steer_type: int, reversed_: bool
) -> None:
    """``Mode::get_pilot_input``: types 0 and 2 reverse the steering while the throttle is
    negative. A skid-steering boat (``SERVO1_FUNCTION`` 73, ``SERVO3_FUNCTION`` 74) then turns
    the other way; a boat with a steering servo (26 and 70, the firmware's) reverses it again in
    its motors (``AP_MotorsUGV::output_regular``), so there type 3 is the one reversed."""
    frame = {"SERVO1_FUNCTION": 73, "SERVO3_FUNCTION": 74} if skid else {}
    ap = Autopilot(with_params(PILOT_STEER_TYPE=steer_type, **frame))
    assert ap.skid == skid
    arm_manual(ap)
    ap.handle(manual(z=200, y=300), 0.1)
    assert ap.actuator_commands() == pytest.approx((100.0, 30.0))  # ahead: as read
    ap.handle(manual(z=-200, y=300), 0.2)
    assert ap.actuator_commands() == pytest.approx((-100.0, -30.0 if reversed_ else 30.0))


def test_two_paddles_read_the_channels_as_left_and_right() -> None:
    """``PILOT_STEER_TYPE`` 1: the steering channel is the left paddle, the throttle channel the
    right; throttle is their mean and steering half their difference, to the microsecond."""
    ap = Autopilot(with_params(PILOT_STEER_TYPE=1))
    arm_manual(ap)
    ap.handle(rc(1701, 65535, 1501), 0.1)  # left 201/400, right 1/400
    thr, steer = ap.actuator_commands()
    assert thr == pytest.approx(500.0 * 0.5 * (201 + 1) / 400)
    assert steer == pytest.approx(100.0 * 0.5 * (201 - 1) / 400)


def test_the_throttle_slews_one_loop_tick_at_a_time() -> None:
    """``AP_MotorsUGV::get_slew_limited_throttle``: ``MOT_SLEWRATE`` 100 (the firmware's) lets
    the throttle move 100 % a second, 0.25 % a tick of the 400 Hz loop; the outputs change
    only on ticks. On a skid-steering boat the default steer type reverses the steering of a
    throttle astern, except while the slew still has the throttle ahead."""
    ap = Autopilot(
        with_params(MOT_SLEWRATE=100, PILOT_STEER_TYPE=0, SERVO1_FUNCTION=73, SERVO3_FUNCTION=74)
    )
    arm_manual(ap)
    ap.step_motors(0.0)
    ap.handle(manual(z=1000, y=0), 0.0)
    assert ap.actuator_commands() == (0.0, 0.0)  # not until the next tick
    assert ap.motors_due_s() == pytest.approx(0.0025)
    ap.step_motors(0.0025)
    assert ap.actuator_commands()[0] == pytest.approx(500.0 * 0.0025)
    ap.step_motors(0.5)  # ticks that passed without a call, taken at once
    assert ap.actuator_commands()[0] == pytest.approx(250.0)
    ap.step_motors(1.2)
    assert ap.actuator_commands()[0] == pytest.approx(500.0)
    ap.handle(manual(z=-400, y=200), 1.2)  # astern, turning to starboard
    ap.step_motors(1.5)
    thr, steer = ap.actuator_commands()  # the slew still ahead: the steering as read
    assert thr == pytest.approx(500.0 * (1.0 - 0.3)) and steer == pytest.approx(20.0)
    ap.step_motors(3.1)  # astern now: reversed
    assert ap.actuator_commands() == pytest.approx((-200.0, -20.0))
    off = Autopilot(with_params(MOT_SLEWRATE=0))
    arm_manual(off)
    off.handle(manual(z=1000, y=0), 0.0)
    assert off.actuator_commands()[0] == 500.0 and off.motors_due_s() == float("inf")


def test_hold_slews_the_throttle_to_none_and_disarming_cuts_the_thrust_at_once() -> None:
    """``ModeHold::update`` asks for no throttle; ``MOT_SLEWRATE`` 100 takes the thrust there
    0.25 % a tick, as from any setpoint, and VFR_HUD's throttle with it. Disarmed
    (``AP_MotorsUGV::output``) the outputs are at trim at once, while the slewed throttle
    still decays: armed again within the second, MANUAL's throttle starts from where it is."""
    ap = Autopilot(with_params(MOT_SLEWRATE=100))
    arm_manual(ap)
    ap.step_motors(0.0)
    ap.handle(manual(z=1000, y=300), 0.0)
    ap.step_motors(1.2)
    assert ap.actuator_commands() == pytest.approx((500.0, 30.0))
    ap.handle(command(MAV.MAV_CMD_DO_SET_MODE, MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4), 1.2)
    assert ap.mode == RoverMode.HOLD
    ap.step_motors(1.45)  # 100 ticks of 0.25 %
    assert ap.actuator_commands() == pytest.approx((375.0, 0.0))
    assert ap.throttle == pytest.approx(0.75)
    ap.step_motors(2.2)
    assert ap.actuator_commands() == (0.0, 0.0) and ap.throttle == 0.0
    ap.handle(command(MAV.MAV_CMD_DO_SET_MODE, MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0), 2.2)
    ap.step_motors(3.2)  # MANUAL again: the override still asks for full throttle
    assert ap.actuator_commands()[0] == pytest.approx(500.0)
    ap.handle(command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 0), 3.2)
    ap.step_motors(3.2025)
    assert ap.actuator_commands() == (0.0, 0.0)  # at once
    ap.step_motors(3.5)
    ap.handle(command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1), 3.5)
    ap.step_motors(3.5025)  # 0.3 s decayed 30 %; one tick up again
    assert ap.actuator_commands()[0] == pytest.approx(500.0 * 0.7025)
    at_once = Autopilot(with_params(MOT_SLEWRATE=0))
    arm_manual(at_once)
    at_once.handle(manual(z=1000, y=0), 0.0)
    at_once.handle(command(MAV.MAV_CMD_DO_SET_MODE, MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4), 0.1)
    assert at_once.actuator_commands() == (0.0, 0.0)


def test_each_throttle_output_starts_at_thr_min_and_undoes_the_thrust_curve() -> None:
    """``AP_MotorsUGV::get_scaled_throttle``: ``MOT_THR_MIN`` lifts an output to start there
    either side of zero; ``MOT_THST_EXPO`` e bends it by the inverse of the thrust curve
    (1 - e) x + e x^2 the firmware takes the thruster to have, so a thruster with that curve
    gives the throttle asked for. Zero stays zero; an exponent outside [-1, 1] is ignored."""
    assert scaled_throttle(0.0, 10.0, 0.3) == 0.0
    assert scaled_throttle(1.0, 10.0, 0.0) == pytest.approx(10.9)
    assert scaled_throttle(-1.0, 10.0, 0.0) == pytest.approx(-10.9)
    assert scaled_throttle(100.0, 10.0, 0.0) == pytest.approx(100.0)
    for e in (-0.5, 0.2, 0.6, 1.0):
        for t in (-80.0, -5.0, 3.0, 50.0, 100.0):
            x = scaled_throttle(t, 0.0, e) / 100.0
            assert abs(x) <= 1.0 and math.copysign(1.0, x) == math.copysign(1.0, t)
            assert math.copysign((1 - e) * abs(x) + e * x * x, x) == pytest.approx(t / 100.0)
    assert scaled_throttle(50.0, 0.0, 1.5) == 50.0


def test_the_skid_steering_mixer_scales_back_by_its_priority_and_asymmetry() -> None:
    """``AP_MotorsUGV::output_skid_steering``: past full scale, ``MOT_STR_THR_MIX`` 0.5 scales
    throttle and steering back fairly, 1 keeps the steering, 0.2 most of the throttle.
    ``MOT_THST_ASYM`` 2 (astern half as strong) halves the range astern and doubles the
    outputs there."""
    fair = 1.0 / 1.4
    assert skid_mix(80.0, 2700.0, 1.0, 0.5) == pytest.approx((0.8 * fair, 0.6 * fair))
    assert skid_mix(80.0, 2700.0, 1.0, 1.0) == pytest.approx((0.4, 0.6))
    t = 0.8 * (fair + 0.6 * (1.0 - fair))  # linear_interpolate(fair, 1, 0.3, 0, 0.5)
    assert skid_mix(80.0, 2700.0, 1.0, 0.2) == pytest.approx((t, 1.0 - t))
    assert skid_mix(30.0, 1350.0, 1.0, 0.5) == (0.3, 0.3)  # within full scale: as they are
    astern = skid_mix(-100.0, 0.0, 2.0, 0.5)
    assert astern == (-0.5, 0.0) and skid_motors(*astern, 2.0) == (-1.0, -1.0)
    assert skid_motors(0.25, 0.5, 2.0) == (0.75, -0.5)


def test_a_throttle_output_changing_sign_waits_out_the_reversal_delay() -> None:
    """``ReverseThrottle::output``: (output, last throttle passed, its time)."""
    assert reverse_delayed(40.0, 0.0, -math.inf, 1.0, 0.5) == (40.0, 40.0, 1.0)
    assert reverse_delayed(-40.0, 40.0, 1.0, 1.3, 0.5) == (0.0, 40.0, 1.0)
    assert reverse_delayed(0.0, 40.0, 1.0, 1.4, 0.5) == (0.0, 40.0, 1.0)  # passes, forgotten
    assert reverse_delayed(-40.0, 40.0, 1.0, 1.5, 0.5) == (-40.0, -40.0, 1.5)


def test_the_motors_parameters_reach_the_hull_on_both_frames() -> None:
    """The output stage after MANUAL, against the simulated hull's linear, symmetric thrust:
    ``MOT_THR_MIN`` 10 makes a 1 % setpoint 10.9 % of full force (VFR_HUD still says 1 %),
    ``MOT_THST_ASYM`` 2 on a skid-steering boat doubles a half-astern setpoint,
    ``MANUAL_STR_EXPO`` bends the steering by ``input_expo``, and ``MOT_REV_DELAY`` 0.5 holds
    the thrust at zero for 0.5 s after the last tick ahead."""
    servo = Autopilot(with_params(MOT_THR_MIN=10))
    arm_manual(servo)
    servo.handle(manual(z=10, y=0), 0.0)  # 1504 us: 1 %
    assert servo.actuator_commands()[0] == pytest.approx(500.0 * 0.109)
    assert servo.throttle == pytest.approx(0.01)
    skid = Autopilot(with_params(MOT_THST_ASYM=2, SERVO1_FUNCTION=73, SERVO3_FUNCTION=74))
    arm_manual(skid)
    skid.handle(manual(z=-500, y=0), 0.0)
    assert skid.actuator_commands() == pytest.approx((-500.0, 0.0))
    plain = Autopilot(with_params(SERVO1_FUNCTION=73, SERVO3_FUNCTION=74))
    arm_manual(plain)
    plain.handle(manual(z=-500, y=0), 0.0)
    assert plain.actuator_commands() == pytest.approx((-250.0, 0.0))
    bent = Autopilot(with_params(MANUAL_STR_EXPO=0.35))
    arm_manual(bent)
    bent.handle(manual(z=0, y=200), 0.0)  # 1580 us: 20 % of the steering
    assert bent.actuator_commands()[1] == pytest.approx(100.0 * 0.65 * 0.2 / (1 - 0.35 * 0.2))
    delayed = Autopilot(with_params(MOT_REV_DELAY=0.5))
    assert delayed.motors_due_s() == pytest.approx(0.0)  # the outputs tick
    arm_manual(delayed)
    delayed.handle(manual(z=400, y=0), 0.0)
    delayed.step_motors(0.0)
    assert delayed.actuator_commands()[0] == pytest.approx(200.0)
    delayed.step_motors(0.9975)  # the loop ran on, ahead, to the tick before the reversal
    delayed.handle(manual(z=-400, y=0), 1.0)
    delayed.step_motors(1.0)
    assert delayed.actuator_commands() == (0.0, 0.0)
    delayed.step_motors(1.49)
    assert delayed.actuator_commands() == (0.0, 0.0)
    delayed.step_motors(1.5)
    assert delayed.actuator_commands()[0] == pytest.approx(-200.0)


def test_the_firmware_dead_zone_swallows_small_setpoints() -> None:
    ap = Autopilot(with_params(RC3_DZ=30, RC1_DZ=30))  # ArduPilot's default dead zone
    arm_manual(ap)
    ap.handle(manual(z=70, y=70), 0.1)  # 1528 us: inside 1500 +- 30
    assert ap.actuator_commands() == (0.0, 0.0)
    ap.handle(manual(z=100, y=0), 0.2)  # 1540 us: 2 % (whole percent)
    assert ap.actuator_commands()[0] == pytest.approx(10.0)


def test_who_drives_the_outputs_and_setpoints_that_read_as_none() -> None:
    """``output_source``: nothing disarmed or before any setpoint; the companion's setpoints,
    or NEUTRAL where they read as no throttle and no steering, also through a dead zone set
    after they came (the answer kept between calls follows the parameters)."""
    ap = Autopilot(with_params())
    companion = (255, 190)
    assert ap.output_source(companion) == OutputSource.NONE
    arm_manual(ap)
    assert ap.output_source(companion) == OutputSource.NONE
    ap.handle(manual(z=70, y=70), 0.1)  # 1535 us: 7 %, and 315 cd
    assert ap.output_source(companion) == OutputSource.COMPANION
    assert ap.output_source((245, 191)) == OutputSource.OTHER
    ap.params.set("RC3_DZ", 40.0)
    ap.params.set("RC1_DZ", 40.0)
    assert ap.output_source(companion) == OutputSource.NEUTRAL
    ap.params.set("RC1_DZ", 0.0)
    assert ap.output_source(companion) == OutputSource.COMPANION
    ap.handle(manual(z=0, y=0), 0.2)
    assert ap.output_source(companion) == OutputSource.NEUTRAL


@pytest.mark.parametrize(
    ("msg", "counter"),
    [
        (lambda: manual(800, 0, sysid=77, compid=1), "dropped_not_gcs"),
        (lambda: manual(800, 0, target=9), "dropped_not_addressed"),
        # the vessel's own system id is heard, but is no ground station: no setpoints
        (lambda: manual(800, 0, sysid=SYSID, compid=191), "dropped_not_gcs_setpoint"),
        (lambda: rc(1900, 65535, 1900, sysid=SYSID, compid=191), "dropped_not_gcs_setpoint"),
        (lambda: command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 0, sysid=77), "dropped_not_gcs"),
    ],
)
def test_what_it_should_not_take_changes_nothing_and_is_counted(
    msg: Callable[[], Any], counter: str
) -> None:
    ap = Autopilot(CONFIG)
    arm_manual(ap)
    ap.handle(manual(300, 0), 0.0)
    before = ap.actuator_commands()
    assert ap.handle(msg(), 0.5) == []
    assert ap.actuator_commands() == before and ap.armed
    assert ap.counters[counter] == 1


def test_firmware_defaults_hear_anyone_but_take_setpoints_from_sysid_255_only() -> None:
    ap = Autopilot(with_params(firmware=1, FS_THR_ENABLE=0, MOT_SLEWRATE=0))
    out = ap.handle(command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1, sysid=77), 0.0)
    assert isinstance(out[0], Ack) and out[0].result == MAV.MAV_RESULT_ACCEPTED  # MAV_OPTIONS 0
    arm_manual(ap)
    ap.handle(manual(1000, 0, sysid=245, compid=190), 0.1)  # MAVSDK's default id
    assert ap.actuator_commands() == (0.0, 0.0)
    assert ap.counters["dropped_not_gcs_setpoint"] == 1
    ap.handle(manual(1000, 0, sysid=255, compid=191), 0.2)
    assert ap.actuator_commands()[0] == pytest.approx(500.0)


def test_gcs_sysid_range() -> None:
    ranged = Autopilot(with_params(MAV_GCS_SYSID=250, MAV_GCS_SYSID_HI=255))
    assert ranged.sysid_is_gcs(252) and ranged.sysid_is_gcs(250) and not ranged.sysid_is_gcs(249)
    single = Autopilot(with_params(MAV_GCS_SYSID=200, MAV_GCS_SYSID_HI=100))  # HI below: one id
    assert single.sysid_is_gcs(200) and not single.sysid_is_gcs(255)


def test_rc_override_per_channel_release_leave_alone_and_expiry() -> None:
    ap = Autopilot(with_params(RC_OVERRIDE_TIME=3.0, FS_THR_ENABLE=0))
    arm_manual(ap)
    ap.handle(rc(1600, 65535, 1700), 0.0)
    ap.handle(rc(65535, 65535, 1800), 1.0)  # throttle only; steering left alone
    assert ap.actuator_commands() == pytest.approx((375.0, 25.0))
    ap.handle(rc(0), 1.5)  # 0 releases steering
    assert ap.actuator_commands() == pytest.approx((375.0, 0.0))
    ap.update(3.9)
    assert ap.actuator_commands()[0] == pytest.approx(375.0)
    ap.update(4.01)  # throttle set at 1.0 lives RC_OVERRIDE_TIME
    assert ap.actuator_commands() == (0.0, 0.0) and ap.counters["overrides_expired"] == 1
    forever = Autopilot(with_params(RC_OVERRIDE_TIME=-1, FS_THR_ENABLE=0))
    arm_manual(forever)
    forever.handle(rc(65535, 65535, 1900), 0.0)
    forever.update(1000.0)
    assert forever.actuator_commands()[0] == pytest.approx(500.0)


def rover(**values: float) -> Autopilot:
    """An autopilot on the fleet's file with ``values`` over it, reading as Rover reads."""
    return Autopilot(dataclasses.replace(with_params(**values), rc_input=RC_INPUT_SCHEDULED))


def test_rover_acts_on_a_setpoint_at_its_next_read_of_the_rc_input() -> None:
    """``Rover::read_radio`` runs at 50 Hz, every 8th tick of the fleet's 400 Hz loop, before
    the GCS task of its tick: a setpoint handled between reads acts from the next; one handled
    on a read's instant waits for the one after; of two between reads only the second acts,
    and the first is counted as never read."""
    ap = rover()
    arm_manual(ap)
    ap.handle(manual(800, 0), 0.105)
    assert ap.actuator_commands() == (0.0, 0.0)  # stored, not read
    assert ap.read_radio_due_s() == pytest.approx(0.12)
    ap.read_radio(0.119)
    assert ap.actuator_commands() == (0.0, 0.0)
    ap.read_radio(0.12)
    assert ap.actuator_commands()[0] == pytest.approx(400.0)
    assert ap.read_radio_due_s() == math.inf  # nothing new to read
    ap.handle(manual(-800, 0), 0.14)  # on a read's instant: after the read, in the GCS task
    ap.read_radio(0.14)
    assert ap.actuator_commands()[0] == pytest.approx(400.0)
    ap.handle(manual(200, 0), 0.15)  # overwrites the -800 before any read
    ap.read_radio(0.16)
    assert ap.actuator_commands()[0] == pytest.approx(100.0)
    assert ap.counters["setpoints_unread"] == 1
    # a read that is missed is caught up when the next setpoint comes: it read the old one
    ap.handle(manual(600, 0), 0.17)
    ap.handle(manual(1000, 0), 0.185)
    assert ap.actuator_commands()[0] == pytest.approx(300.0)  # read at 0.18
    assert ap.counters["setpoints_unread"] == 1
    # at a main loop of 63 Hz the task runs every tick: every 15.873 ms
    fast = rover(SCHED_LOOP_RATE=63)
    arm_manual(fast)
    fast.handle(manual(800, 0), 0.01)
    assert fast.read_radio_due_s() == pytest.approx(0.015873)


def test_the_offline_engine_acts_on_a_setpoint_from_the_step_rover_reads_it() -> None:
    """``read_radio_step`` (the offline kernel's) is the step at or after the read the
    autopilot acts from, for setpoints handled on 1 ms physics steps, either side of the reads
    and on them, from a boot at -1 s (the offline start) and at 0."""
    dt = 0.001
    for anchor in (0.0, -1.0):
        for handled in range(0, 95):
            ap = rover()
            arm_manual(ap)
            t = handled * dt
            ap.handle(manual(800, 0), t - anchor)  # the autopilot's time from its boot
            acts = ap.read_radio_due_s() + anchor
            assert read_radio_step(handled, dt, 0.02, anchor) == math.ceil(acts / dt - 1e-6)
            ap.read_radio(acts - anchor - 1e-6)
            assert ap.actuator_commands() == (0.0, 0.0)
            ap.read_radio(acts - anchor)
            assert ap.actuator_commands()[0] == pytest.approx(400.0)
    assert read_radio_step(7, dt, 0.0, 0.0) == 7  # read as handled


def test_an_expired_override_keeps_driving_until_the_radio_failsafe_zeroes_the_input() -> None:
    """Without a receiver Rover reads no new RC input once the overrides stop, and
    ``RC_Channel::update`` keeps a channel whose override expired, or was released, at its
    last reading: the last setpoint still drives. With ``FS_THR_ENABLE`` the radio failsafe's
    condition, no valid RC input for ``RC_FS_TIMEOUT``, zeroes MANUAL's input at once
    (``Mode::get_pilot_input``), and ``FS_ACTION`` follows ``FS_TIMEOUT`` later."""
    ap = rover(RC_OVERRIDE_TIME=1.0, FS_GCS_ENABLE=0, FS_THR_ENABLE=0)
    arm_manual(ap)
    ap.handle(manual(800, 0), 0.0)
    ap.read_radio(0.02)
    ap.update(5.0)
    ap.read_radio(5.0)
    assert ap.counters["overrides_expired"] == 2  # both channels'
    assert ap.actuator_commands()[0] == pytest.approx(400.0)  # still the last reading
    assert ap.output_source((255, 190)) == OutputSource.COMPANION  # its last setpoint
    ap.handle(rc(0, 65535, 0), 5.0)  # released: nothing new to read, the reading stays
    ap.read_radio(5.1)
    assert ap.actuator_commands()[0] == pytest.approx(400.0)
    guarded = rover(RC_OVERRIDE_TIME=1.0, FS_GCS_ENABLE=0, FS_THR_ENABLE=1, RC_FS_TIMEOUT=0.5)
    arm_manual(guarded)
    guarded.handle(manual(800, 0), 0.0)
    guarded.read_radio(0.02)
    guarded.update(0.53)
    assert guarded.actuator_commands()[0] == pytest.approx(400.0)
    guarded.update(0.54)  # the first read more than 0.5 s after the read at 0.02
    assert guarded.actuator_commands() == (0.0, 0.0) and guarded.mode == RoverMode.MANUAL
    guarded.update(2.1)  # and FS_TIMEOUT (1.5 s) later, FS_ACTION: HOLD
    assert guarded.mode == RoverMode.HOLD


def test_rover_judges_its_radio_failsafe_after_each_read() -> None:
    """``Rover::read_radio`` runs ``radio_failsafe_check`` after each 50 Hz read, so the
    condition begins on a read, the first more than ``RC_FS_TIMEOUT`` after the last valid
    input (``millis() - last_valid_rc_ms > timeout``), however late the simulator looks; it
    ends on the read that takes a new override; ``FS_ACTION`` comes on the first read more
    than ``FS_TIMEOUT`` after it began (``Rover::failsafe_trigger``). ``failsafe_due_s``
    names each of those reads, so the simulator stops there."""
    ap = rover(FS_GCS_ENABLE=0, FS_THR_ENABLE=1, RC_FS_TIMEOUT=1.0, FS_TIMEOUT=1.5)
    arm_manual(ap)
    ap.handle(manual(800, 0), 0.105)
    ap.read_radio(0.12)  # the last valid input
    ap.update(0.12)
    assert ap.failsafe_due_s() == pytest.approx(1.14)  # 1.12 is not more than 1 s after it
    ap.update(1.13)
    assert not ap.failsafe_bits and ap.actuator_commands()[0] == pytest.approx(400.0)
    ap.update(1.15)  # looked at late: it began on the read at 1.14
    assert ap.failsafe_bits and ap.actuator_commands() == (0.0, 0.0)
    assert ap.radio_losses[-1].from_s == pytest.approx(1.14)
    assert ap.failsafe_start_s == pytest.approx(1.14)
    assert ap.failsafe_due_s() == pytest.approx(2.66)  # 2.64 is 1.5 s on, not more
    ap.handle(manual(400, 0), 1.5)  # back before FS_ACTION: valid from the next read
    assert ap.read_radio_due_s() == pytest.approx(1.52)
    ap.read_radio(1.52)
    assert not ap.failsafe_bits and ap.actuator_commands()[0] == pytest.approx(200.0)
    assert ap.radio_losses[-1].to_s == pytest.approx(1.52)
    assert ap.update(1.53) == [] and ap.counters["failsafe"] == 0
    assert ap.failsafe_due_s() == pytest.approx(2.54)
    assert ap.update(2.54) == [] and ap.failsafe_bits  # lost again: nothing since 1.52
    assert ap.update(4.04) == [] and ap.mode == RoverMode.MANUAL  # 1.5 s on the read at 4.04
    assert texts(ap.update(4.065)) == ["Radio Failsafe", "Mode HOLD"]  # judged at 4.06
    assert ap.failsafe_due_s() == math.inf
    assert [(r.from_s, r.to_s) for r in ap.radio_losses][-2:] == [
        (pytest.approx(1.14), pytest.approx(1.52)),
        (pytest.approx(2.54), None),
    ]


def test_who_sets_the_actuators() -> None:
    """What ``outputs-<id>.csv`` records: nothing until armed in MANUAL with both channels
    overridden; the companion when it wrote them; another GCS id, or one channel only, is
    someone else; an expired override is nothing again, and navigation is the autopilot's."""
    companion = (255, 190)  # the frames' sender
    ap = Autopilot(with_params(RC_OVERRIDE_TIME=1.0))
    assert ap.output_source(companion) == OutputSource.NONE
    ap.handle(manual(800, 0), 0.0)  # kept, but disarmed in HOLD
    assert ap.output_source(companion) == OutputSource.NONE
    arm_manual(ap, 0.1)
    assert ap.output_source(companion) == OutputSource.COMPANION
    ap.handle(manual(800, 0, sysid=250), 0.2)  # another ground station took over
    assert ap.output_source(companion) == OutputSource.OTHER
    ap.handle(manual(800, 0, compid=230), 0.25)  # the same id, another component (MAVProxy)
    assert ap.output_source(companion) == OutputSource.OTHER
    ap.handle(manual(800, 0), 0.3)
    assert ap.output_source(companion) == OutputSource.COMPANION
    ap.handle(rc(0), 0.4)  # steering released: the throttle alone is the companion's
    assert ap.output_source(companion) == OutputSource.OTHER
    ap.update(1.5)  # the throttle's override expired too
    assert ap.output_source(companion) == OutputSource.NONE
    ap.handle(command(MAV.MAV_CMD_DO_SET_MODE, MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 15), 1.6)
    assert ap.mode == RoverMode.GUIDED and ap.output_source(companion) == OutputSource.OTHER


def test_setpoints_outside_manual_are_kept_and_act_in_manual() -> None:
    ap = Autopilot(CONFIG)
    ap.handle(command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1), 0.0)  # armed, still HOLD
    ap.handle(manual(800, 0), 0.1)
    assert ap.actuator_commands() == (0.0, 0.0)
    assert ap.counters["setpoints_not_manual"] == 1
    ap.handle(command(MAV.MAV_CMD_DO_SET_MODE, MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0), 0.2)
    assert ap.actuator_commands()[0] == pytest.approx(400.0)


def test_gcs_failsafe_after_its_timeout_and_fs_timeout() -> None:
    ap = Autopilot(with_params(FS_GCS_TIMEOUT=2.0, FS_TIMEOUT=1.5, FS_THR_ENABLE=0))
    arm_manual(ap, 10.0)
    assert ap.update(30.0) == []  # never seen a GCS: never fails safe for it
    ap.handle(heartbeat(sysid=255, compid=190), 30.0)
    ap.handle(manual(500, 0), 30.5)  # a setpoint counts as seen too
    assert ap.update(32.49) == []
    assert ap.update(32.5) == []  # condition from here (2 s)
    assert ap.update(34.0) == []  # lasted exactly FS_TIMEOUT: not yet
    out = ap.update(34.01)
    assert texts(out) == ["GCS Failsafe", "Mode HOLD"]
    assert (ap.mode, ap.failsafe, ap.armed) == (RoverMode.HOLD, True, True)
    assert ap.overrides == {} and ap.actuator_commands() == (0.0, 0.0)
    assert ap.system_status() == MAV.MAV_STATE_CRITICAL
    assert ap.update(40.0) == []  # once
    ap.handle(heartbeat(sysid=250, compid=1), 41.0)
    assert texts(ap.update(41.0)) == ["GCS Failsafe Cleared"]
    assert not ap.failsafe and ap.mode == RoverMode.HOLD  # Rover stays in HOLD


def test_rover_judges_its_gcs_failsafe_at_its_10_hz_check() -> None:
    """``Rover::gcs_failsafe_check`` runs at 10 Hz, every 40th tick of the fleet's 400 Hz loop:
    the condition begins at the first check at least ``FS_GCS_TIMEOUT`` after the last
    message, ``FS_TIMEOUT`` is judged at the checks when the radio failsafe is off (the reads
    call ``failsafe_trigger`` only with it on), and a message ends it at the next check."""
    ap = rover(FS_THR_ENABLE=0, FS_GCS_TIMEOUT=2.0, FS_TIMEOUT=1.5)
    arm_manual(ap, 10.0)
    ap.handle(heartbeat(sysid=255, compid=190), 30.03)  # between the checks at 30.0 and 30.1
    assert ap.failsafe_due_s() == pytest.approx(32.1)  # the first check 2 s after it
    assert ap.update(32.09) == [] and ap.failsafe_bits == 0
    assert ap.update(32.1) == [] and ap.failsafe_bits == FAILSAFE_GCS
    assert ap.failsafe_start_s == pytest.approx(32.1)
    # 32.1 + 1.5 = 33.6 is not more than FS_TIMEOUT: the check after it acts
    assert ap.failsafe_due_s() == pytest.approx(33.7)
    assert ap.update(33.69) == []
    assert texts(ap.update(33.7)) == ["GCS Failsafe", "Mode HOLD"]
    ap.handle(heartbeat(sysid=255, compid=190), 40.05)
    assert ap.update(40.05) == [] and ap.failsafe  # the check at 40.0 did not hear it
    assert ap.failsafe_due_s() == pytest.approx(40.1)
    assert texts(ap.update(40.1)) == ["GCS Failsafe Cleared"]


def test_a_gcs_failsafe_check_is_judged_on_what_it_heard_when_updated_late() -> None:
    """Between two updates a check may pass and a message follow it: the check saw the
    silence before the message, so the condition began there and lasts to the next check."""
    ap = rover(FS_THR_ENABLE=0, FS_GCS_TIMEOUT=2.0, FS_TIMEOUT=1.5)
    arm_manual(ap, 10.0)
    ap.handle(heartbeat(sysid=255, compid=190), 30.03)
    ap.handle(manual(500, 0), 32.15)  # after the check at 32.1, with no update between
    assert ap.update(32.15) == [] and ap.failsafe_bits == FAILSAFE_GCS
    assert ap.failsafe_start_s == pytest.approx(32.1)
    assert ap.update(32.2) == [] and ap.failsafe_bits == 0
    late = rover(FS_THR_ENABLE=0, FS_GCS_TIMEOUT=2.0, FS_TIMEOUT=1.5)
    arm_manual(late, 10.0)
    late.handle(heartbeat(sysid=255, compid=190), 30.03)
    assert texts(late.update(33.75)) == ["GCS Failsafe", "Mode HOLD"]  # as if at 33.7
    assert late.failsafe_start_s == pytest.approx(32.1)


def test_a_mode_entered_between_gcs_checks_is_judged_at_the_next() -> None:
    """``failsafe_trigger`` runs at the reads and checks only. A boat armed in HOLD under a
    lasting GCS condition and put in MANUAL between two checks fails safe at the next check;
    if a ground station was heard before that check, the check ends the condition instead
    (seen in the fleet: a ground station's heartbeat, then its mode command)."""
    for heard in (False, True):
        ap = rover(FS_THR_ENABLE=0, FS_GCS_TIMEOUT=2.0, FS_TIMEOUT=1.5)
        ap.handle(heartbeat(sysid=255, compid=190), 0.0)
        ap.handle(command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1), 0.0)
        for k in range(1, 1001):
            assert ap.update(k * 0.01) == []  # in HOLD: no action
        assert ap.failsafe_bits == FAILSAFE_GCS and ap.mode == RoverMode.HOLD
        if heard:
            ap.handle(heartbeat(sysid=255, compid=190), 10.005)
        ap.handle(
            command(MAV.MAV_CMD_DO_SET_MODE, MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0), 10.006
        )
        assert ap.update(10.006) == [] and ap.update(10.099) == []
        out = texts(ap.update(10.1))
        if heard:
            assert out == [] and ap.failsafe_bits == 0 and ap.mode == RoverMode.MANUAL
        else:
            assert out == ["GCS Failsafe", "Mode HOLD"]


def test_a_heartbeat_from_a_non_gcs_id_does_not_keep_the_failsafe_away() -> None:
    ap = Autopilot(with_params(FS_GCS_TIMEOUT=2.0))
    arm_manual(ap)
    ap.handle(heartbeat(sysid=255), 0.0)
    for k in range(1, 8):
        ap.handle(heartbeat(sysid=SYSID, compid=191), float(k))  # own id: heard, not a GCS
        ap.update(float(k))
    assert ap.failsafe and ap.mode == RoverMode.HOLD


def test_radio_failsafe_without_rc_input_and_not_in_hold() -> None:
    ap = Autopilot(with_params(FS_THR_ENABLE=1, RC_FS_TIMEOUT=1.0, FS_TIMEOUT=1.5))
    assert ap.update(0.0) == []  # no RC ever: the condition holds from the start ...
    assert ap.update(5.0) == []  # ... but does not act in HOLD
    arm_manual(ap, 5.0)
    assert texts(ap.update(5.1)) == ["Radio Failsafe", "Mode HOLD"]
    streaming = Autopilot(
        with_params(FS_THR_ENABLE=1, RC_FS_TIMEOUT=1.0, FS_TIMEOUT=1.5, FS_GCS_ENABLE=0)
    )
    arm_manual(streaming)
    for k in range(1, 100):
        streaming.handle(manual(100, 0), k * 0.05)
        assert streaming.update(k * 0.05) == []
    assert streaming.update(6.0) == []  # the last at 4.95: lost after 1.0 s ...
    assert streaming.update(6.01) == [] and streaming.failsafe_bits
    assert texts(streaming.update(7.52)) == ["Radio Failsafe", "Mode HOLD"]  # ... then 1.5 s


def test_failsafe_actions_nothing_disarm_and_continue_auto() -> None:
    nothing = Autopilot(with_params(FS_ACTION=0, FS_GCS_TIMEOUT=2.0, FS_THR_ENABLE=0))
    arm_manual(nothing)
    nothing.handle(heartbeat(sysid=255), 0.0)
    nothing.update(2.0)
    assert texts(nothing.update(3.6)) == ["GCS Failsafe"] and nothing.mode == RoverMode.MANUAL
    disarm = Autopilot(with_params(FS_ACTION=5, FS_GCS_TIMEOUT=2.0, FS_THR_ENABLE=0))
    arm_manual(disarm)
    disarm.handle(heartbeat(sysid=255), 0.0)
    disarm.update(2.0)
    disarm.update(3.6)
    assert not disarm.armed
    leader = Autopilot(
        dataclasses.replace(with_params(FS_GCS_ENABLE=2, FS_THR_ENABLE=0), has_path=True)
    )
    leader.handle(command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1), 0.0)
    leader.handle(command(MAV.MAV_CMD_DO_SET_MODE, MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 10), 0)
    leader.handle(heartbeat(sysid=255), 0.0)
    leader.update(2.0)
    assert texts(leader.update(3.6)) == ["GCS Failsafe", "Failsafe - Continuing Auto Mode"]
    assert leader.mode == RoverMode.AUTO


def test_message_interval_and_request_message() -> None:
    ap = Autopilot(CONFIG)
    out = ap.handle(command(MAV.MAV_CMD_SET_MESSAGE_INTERVAL, 331, 5000), 0.0)  # ODOMETRY
    assert out[1] == SetInterval("ODOMETRY", 0.005)
    out = ap.handle(command(MAV.MAV_CMD_SET_MESSAGE_INTERVAL, 331, -1), 0.0)
    assert out[1] == SetInterval("ODOMETRY", float("inf"))
    out = ap.handle(command(MAV.MAV_CMD_REQUEST_MESSAGE, 49), 0.0)  # GPS_GLOBAL_ORIGIN
    assert out[1] == SendOnce("GPS_GLOBAL_ORIGIN")
    (ack,) = ap.handle(command(MAV.MAV_CMD_REQUEST_MESSAGE, 9999), 0.0)
    assert isinstance(ack, Ack) and ack.result == MAV.MAV_RESULT_DENIED
    out = ap.handle(command(MAV.MAV_CMD_REQUEST_MESSAGE, 148), 0.0)  # AUTOPILOT_VERSION
    assert isinstance(out[1], SendVersion)
    assert out[1].capabilities & MAV.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    assert out[1].capabilities & MAV.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    assert not out[1].capabilities & MAV.MAV_PROTOCOL_CAPABILITY_FTP  # refused
    out = ap.handle(command(MAV.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1), 0.0)
    assert isinstance(out[1], SendVersion)


def test_command_int_is_answered_like_command_long() -> None:
    ap = Autopilot(CONFIG)

    def command_int(cmd: int, *params: float) -> Any:
        p = [*params, *([0.0] * (4 - len(params)))]
        return frame(lambda m: m.command_int_encode(SYSID, 1, 0, cmd, 0, 0, *p, 0, 0, 0.0))

    out = ap.handle(command_int(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1), 0.0)
    assert out[0] == Ack(MAV.MAV_CMD_COMPONENT_ARM_DISARM, MAV.MAV_RESULT_ACCEPTED, 255, 190)
    assert ap.armed
    (ack,) = ap.handle(command_int(MAV.MAV_CMD_DO_SET_SERVO, 1, 1500), 0.0)
    assert ack.result == MAV.MAV_RESULT_UNSUPPORTED  # type: ignore[union-attr]
    # DO_REPOSITION outside GUIDED without the change-mode flag: denied, as Rover does
    (ack,) = ap.handle(command_int(MAV.MAV_CMD_DO_REPOSITION, -1, 0, 0, 0), 0.0)
    assert ack.result == MAV.MAV_RESULT_DENIED  # type: ignore[union-attr]


def test_mavlink_ftp_is_refused_at_once() -> None:
    ap = Autopilot(CONFIG)
    payload = [0] * 251
    payload[0:4] = [7, 0, 0, 4]  # seq 7, session 0, OpenFileRO
    out = ap.handle(frame(lambda m: m.file_transfer_protocol_encode(0, SYSID, 1, payload)), 0.0)
    assert out == [FtpNak(8, 0, 4, 255, 190)]


def test_parameters_are_listed_typed_and_set_with_their_checks() -> None:
    ap = Autopilot(CONFIG)
    values = ap.handle(frame(lambda m: m.param_request_list_encode(SYSID, 1)), 0.0)
    assert all(isinstance(v, ParamValue) for v in values)
    listed = {v.name: v for v in values if isinstance(v, ParamValue)}
    assert listed["FS_TIMEOUT"].value == 1.5 and not listed["FS_TIMEOUT"].integer
    assert listed["SYSID_THISMAV"].value == SYSID and listed["SYSID_THISMAV"].integer
    assert listed["MAV_GCS_SYSID"].value == 245  # the fleet's file over the default 255

    def param_set(name: str, value: float) -> list[Any]:
        return ap.handle(frame(lambda m: m.param_set_encode(SYSID, 1, name.encode(), value, 9)), 0)

    out = param_set("FS_TIMEOUT", 2.0)
    assert out == [ParamValue("FS_TIMEOUT", 2.0, listed["FS_TIMEOUT"].index, len(values))]
    assert ap.params["FS_TIMEOUT"] == 2.0 and ap.counters["param_set"] == 1
    out = param_set("FS_TIMEOUT", 0.2)  # below its range: refused, the value kept
    assert out[0].value == 2.0 and texts(out) == [
        "Param write denied (FS_TIMEOUT): outside [1, 100]"
    ]
    out = param_set("SYSID_THISMAV", 9.0)
    assert out[0].value == SYSID and "read-only" in texts(out)[0]
    assert param_set("NO_SUCH_PARAM", 1.0) == [] and ap.counters["dropped_unknown_parameter"] == 1
    # a value set takes effect at once: the GCS id
    param_set("MAV_GCS_SYSID", 200.0)
    param_set("MAV_GCS_SYSID_HI", 0.0)
    assert ap.sysid_is_gcs(200) and not ap.sysid_is_gcs(255)
