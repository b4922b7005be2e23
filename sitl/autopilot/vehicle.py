"""The autopilot of one vessel as a state machine: modes, arming, setpoints, failsafes.

No sockets and no clocks: ``handle(msg, t_s)`` takes a decoded MAVLink message and the simulated
time, and returns what the vehicle does in reply (acks, parameter values, stream changes, status
texts). Behaviour follows ArduPilot Rover, named where it comes from:

- **Who may drive** (``GCS::sysid_is_gcs``): MANUAL_CONTROL and RC_CHANNELS_OVERRIDE are taken
  only from a ground-station system id: ``MAV_GCS_SYSID``, or the range up to
  ``MAV_GCS_SYSID_HI`` when that is not below it. With ``MAV_OPTIONS`` bit 0 every message from
  another system is dropped (``GCS_MAVLINK::accept_packet``).
- **Setpoints are RC overrides** (``GCS_MAVLINK::manual_override``,
  ``handle_rc_channels_override``): MANUAL_CONTROL y overrides the steering channel (RC1), z the
  throttle channel (RC3), mapped onto ``RCn_MIN..RCn_MAX`` (INT16_MAX releases the channel).
  RC_CHANNELS_OVERRIDE sets channels 1-8 one by one: 0 releases, UINT16_MAX leaves alone. An
  override lives ``RC_OVERRIDE_TIME`` after it was set; it is stored in any mode and acts in
  MANUAL. The channel reads as ArduPilot reads it (``RC_Channel::pwm_to_angle_dz_trim``):
  constrained to its range, a dead zone ``RCn_DZ`` around ``RCn_TRIM``, throttle in whole
  percent, steering in centidegrees of 45 degrees.
- **MANUAL's mixing** (``Mode::get_pilot_input``, ``Mode::get_pilot_desired_steering_and_throttle``,
  ``AP_MotorsUGV::output_regular``, ``AP_MotorsUGV::slew_limit_throttle``;
  ``sitl.autopilot.channels``): ``PILOT_STEER_TYPE`` 0 and 2 reverse the steering while the
  throttle is negative, 1 reads two paddles; a boat with a steering servo (``SERVO1_FUNCTION``
  26, ``SERVO3_FUNCTION`` 70, the firmware's) reverses it again in its motors, a skid-steering
  one (73 and 74) scales throttle and steering down where their sum passes full scale; the
  throttle moves at most ``MOT_SLEWRATE`` % a second, one main-loop tick
  (``SCHED_LOOP_RATE``) at a time, and the outputs change only on those ticks while it does.
  MANUAL bends the steering by ``MANUAL_STR_EXPO``'s curve (``ModeManual::update``,
  ``input_expo``). HOLD asks the motors for no throttle and no steering (``ModeHold::update``),
  and the slew takes the throttle there as from any setpoint; disarmed, the outputs are at trim
  at once while the slewed throttle still decays (``AP_MotorsUGV::output``). The motors'
  output stage follows (``AP_MotorsUGV::output_skid_steering``, ``get_scaled_throttle``,
  ``ReverseThrottle``): the skid-steering mixer (``MOT_THST_ASYM``, ``MOT_STR_THR_MIX``), then
  on each throttle output ``MOT_THR_MIN``, ``MOT_THST_EXPO``'s curve and ``MOT_REV_DELAY`` (on
  ticks too), against a hull whose thrust is linear and symmetric in its outputs.
- **Failsafes** (``Rover::radio_failsafe_check``, ``Rover::gcs_failsafe_check``,
  ``Rover::failsafe_trigger``): the radio failsafe (``FS_THR_ENABLE``) when no RC input or new
  override came for ``RC_FS_TIMEOUT``; the GCS failsafe (``FS_GCS_ENABLE``) when a GCS id once
  seen (HEARTBEAT, MANUAL_CONTROL, RC_CHANNELS_OVERRIDE) was silent for ``FS_GCS_TIMEOUT``.
  Reading as Rover reads, the radio's is judged at the 50 Hz reads, the GCS's at the 10 Hz
  checks. A condition that lasts ``FS_TIMEOUT`` outside HOLD and RTL triggers ``FS_ACTION``
  and clears the overrides; SmartRTL, not simulated, falls through to RTL or HOLD as in Rover
  when a mode cannot be entered.
- **Navigation** (``sitl.autopilot.guided``): GUIDED takes DO_REPOSITION, position, velocity,
  heading and turn-rate targets (SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT with Rover's
  type_mask rules, SET_ATTITUDE_TARGET, a MISSION_ITEM with current = 2) and loiters when a
  target is reached or lapses; RTL sails home (``RTL_SPEED``, else ``WP_SPEED``) and loiters
  there; LOITER holds station (``LOIT_RADIUS``). AUTO sails the mission leg by leg with the
  same LOS guidance, or the scripted path.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections import Counter
from dataclasses import dataclass, field

from pymavlink.dialects.v20.ardupilotmega import MAVLink_message

from sitl.autopilot.channels import (
    STEERING_HIGH,
    THROTTLE_HIGH,
    full_scale_sum,
    manual_pilot,
    motor_steering,
    paddles,
    rc_control_in,
    rc_norm_input_dz,
    reverse_delayed,
    reverses_steering,
    scaled_throttle,
    skid_mix,
    skid_motors,
    slew_limited,
)
from sitl.autopilot.guided import (
    STOP,
    Limits,
    NavTarget,
    Pose,
    PositionTarget,
    attitude_target,
    loiter_at,
    position_target,
    steer,
    to_point,
)
from sitl.autopilot.mission import GLOBAL_FRAMES, MissionItem, MissionStore, Send
from sitl.autopilot.params import (
    STREAM_GROUPS,
    STREAM_PORTS,
    ParameterTable,
    stream_parameter,
)
from sitl.autopilot.rcin import (
    RC_INPUT_SCHEDULED,
    read_radio_index,
    read_radio_period_s,
    scheduler_task_period_s,
)
from sitl.autopilot.streams import SAME_INSTANT_S, TELEMETRY_MESSAGES, LoopClock
from usvlink.geodesy import Datum, geodetic_to_ned
from usvlink.mavlink.ardupilot import (
    STEER_TWO_PADDLES,
    axis_to_pwm,
    input_expo,
    skid_steering,
    sysid_is_gcs,
)
from usvlink.mavlink.codec import (
    INT16_MAX,
    MAV,
    UINT16_MAX,
    ManualControl,
    RoverMode,
)

SUPPORTED_MODES = (
    RoverMode.MANUAL,
    RoverMode.HOLD,
    RoverMode.LOITER,
    RoverMode.AUTO,
    RoverMode.RTL,
    RoverMode.GUIDED,
)
#: Modes in which navigation (``sitl.autopilot.guided``) steers the vessel.
NAVIGATION_MODES = (RoverMode.GUIDED, RoverMode.RTL, RoverMode.LOITER)
NO_DATUM = Datum(0.0, 0.0)
AT_ORIGIN = Pose(0.0, 0.0, 0.0)
#: Mission item 0 before the vehicle knows where it is.
HOME_UNKNOWN = MissionItem(int(MAV.MAV_CMD_NAV_WAYPOINT), int(MAV.MAV_FRAME_GLOBAL), 0, 0)

#: Rover's RC channels: steering on RC1, throttle on RC3 (``RCMAP_ROLL`` / ``RCMAP_THROTTLE``).
STEERING_CHANNEL = 1
THROTTLE_CHANNEL = 3


@dataclass(frozen=True)
class Mixing:
    """MANUAL's mixing and the motors' output stage as the parameters set them
    (``sitl.autopilot.channels``)."""

    steer_type: int  # PILOT_STEER_TYPE
    skid: bool  # SERVO1_FUNCTION and SERVO3_FUNCTION the left and right throttles
    slew_pct_per_s: float  # MOT_SLEWRATE; 0: the throttle at once
    throttle_max_pct: float  # MOT_THR_MAX
    throttle_min_pct: float  # MOT_THR_MIN
    thrust_expo: float  # MOT_THST_EXPO
    thrust_asymmetry: float  # MOT_THST_ASYM
    steering_throttle_mix: float  # MOT_STR_THR_MIX
    reverse_delay_s: float  # MOT_REV_DELAY
    steering_expo: float  # MANUAL_STR_EXPO

    @property
    def ticks(self) -> bool:
        """The outputs change only on main-loop ticks: the slew or the reversal delay is on."""
        return self.slew_pct_per_s > 0.0 or self.reverse_delay_s > 0.0

    @property
    def plain_skid_outputs(self) -> bool:
        """The left and right motors give the mixer's throttle and steering back unchanged."""
        return (
            self.throttle_min_pct == 0.0
            and self.thrust_expo == 0.0
            and self.thrust_asymmetry == 1.0
            and self.reverse_delay_s == 0.0
        )


class OutputSource(enum.IntEnum):
    """What sets the vessel's force and moment (``Autopilot.output_source``): the codes of
    ``outputs-<id>.csv`` (``usvlink.rundir.output_log_path``)."""

    NONE = 0  # nothing: zero, or slewing there (disarmed, HOLD, MANUAL without an override)
    COMPANION = 1  # the companion's setpoints: both channels' overrides, armed in MANUAL
    OTHER = 2  # the autopilot's own navigation or path, or another sender's overrides
    #: the companion's setpoints read as no throttle and no steering, armed in MANUAL: no
    #: force (the neutral ones it feeds while it does not drive, or a command of zero)
    NEUTRAL = 3


#: Failsafe event bits (``Rover.h`` FAILSAFE_EVENT_*), and the words Rover's texts use.
FAILSAFE_THROTTLE = 1
#: the channels RC_CHANNELS_OVERRIDE can set, and RC_CHANNELS reports here
RC_CHANNELS_REPORTED = 8
FAILSAFE_GCS = 2
#: ``Rover::gcs_failsafe_check``'s rate in ``Rover::scheduler_tasks``
GCS_FAILSAFE_CHECK_HZ = 10
FAILSAFE_NAMES = {FAILSAFE_THROTTLE: "Radio", FAILSAFE_GCS: "GCS"}
#: MAV_PROTOCOL_CAPABILITY bits this autopilot honestly has.
CAPABILITIES = (
    MAV.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | MAV.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | MAV.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | MAV.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | MAV.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
    | MAV.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | MAV.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
    | MAV.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
)
#: Commands whose COMMAND_LONG params 5 and 6 are a latitude and longitude in degrees
#: (``GCS_MAVLINK::command_long_stores_location``: converted as to COMMAND_INT's x, y).
LOCATION_COMMANDS = frozenset((int(MAV.MAV_CMD_DO_REPOSITION),))
#: MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
REPOSITION_CHANGE_MODE = 1
#: The messages that set GUIDED targets.
TARGET_MESSAGES = frozenset(
    ("SET_POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_GLOBAL_INT", "SET_ATTITUDE_TARGET")
)
LOCAL_FRAMES = frozenset(
    int(f)
    for f in (
        MAV.MAV_FRAME_LOCAL_NED,
        MAV.MAV_FRAME_LOCAL_OFFSET_NED,
        MAV.MAV_FRAME_BODY_NED,
        MAV.MAV_FRAME_BODY_OFFSET_NED,
    )
)
BODY_FRAMES = frozenset((int(MAV.MAV_FRAME_BODY_NED), int(MAV.MAV_FRAME_BODY_OFFSET_NED)))
#: MAVLink FTP (``FILE_TRANSFER_PROTOCOL``): the NAK opcode and "unknown command".
FTP_NAK = 129
FTP_ERROR_UNKNOWN_COMMAND = 7


@dataclass(frozen=True)
class AutopilotConfig:
    sysid: int
    max_surge_force_n: float
    max_yaw_moment_nm: float
    has_path: bool  # a scripted (u, r) path for AUTO (the paper's global leader)
    params: tuple[tuple[str, float], ...] = ()  # the vessel's parameter file (checked)
    compid: int = 1
    home: MissionItem = HOME_UNKNOWN  # mission item 0
    route: tuple[MissionItem, ...] = ()  # a mission loaded at start (after home)
    datum: Datum = NO_DATUM  # the EKF origin: local NED positions are about it
    #: the SRn_ stream rates as the links start with them (the file's values override)
    streams: tuple[tuple[str, float], ...] = ()
    #: when the overrides are read (``sitl.autopilot.rcin``): by ``Rover::read_radio``, or as
    #: each is handled (an ideal autopilot)
    rc_input: str = RC_INPUT_SCHEDULED


@dataclass(frozen=True)
class Ack:
    command: int
    result: int
    target_system: int
    target_component: int


@dataclass(frozen=True)
class SendOnce:
    message_name: str


@dataclass(frozen=True)
class SetInterval:
    message_name: str
    interval_s: float | None  # None: back to the default; inf: off


@dataclass(frozen=True)
class StreamRequest:
    """A telemetry group's rate; ``link``: "own" or "gcs" (an SRn_ parameter), None for the
    link the request came in on (REQUEST_DATA_STREAM)."""

    stream_id: int
    rate_hz: float
    start: bool
    link: str | None = None


@dataclass(frozen=True)
class StatusText:
    severity: int
    text: str


@dataclass(frozen=True)
class ParamValue:
    name: str
    value: float
    index: int
    count: int
    integer: bool = False


@dataclass(frozen=True)
class SendVersion:
    """AUTOPILOT_VERSION, to the sender."""

    capabilities: int


@dataclass(frozen=True)
class FtpNak:
    """A MAVLink FTP request answered "unknown command" (no FTP here): clients fall back at once."""

    seq: int
    session: int
    req_opcode: int
    target_system: int
    target_component: int


@dataclass(frozen=True)
class MissionSend:
    """A mission-protocol message (``sitl.autopilot.mission.Send``); ``everyone``: on every
    link (MISSION_ITEM_REACHED), else to the peer on the link of the transfer."""

    send: Send
    everyone: bool = False


Action = (
    Ack
    | SendOnce
    | SetInterval
    | StreamRequest
    | StatusText
    | ParamValue
    | SendVersion
    | FtpNak
    | MissionSend
)


#: The radio failsafe's conditions an autopilot keeps (the first ones: boot, and every loss
#: of its companion's setpoints after it); more are counted only.
RADIO_LOSSES_KEPT = 64


@dataclass
class RadioLoss:
    """One radio failsafe condition (``Rover::radio_failsafe_check``), simulated s: the last
    valid RC input before it (None: none since boot), when the condition began (MANUAL takes
    no input from then), when it ended (None: it lasts)."""

    last_input_s: float | None
    from_s: float
    to_s: float | None = None


@dataclass
class Autopilot:
    """Mutable vehicle state; every change goes through ``handle`` or ``update``."""

    config: AutopilotConfig
    mode: RoverMode = RoverMode.HOLD
    armed: bool = False
    manual_since_s: float = 0.0
    mission_start_s: float = 0.0
    counters: Counter[str] = field(default_factory=Counter)
    #: channel -> (PWM us, simulated time set): the RC overrides in force
    overrides: dict[int, tuple[int, float]] = field(default_factory=dict)
    last_rc_input_s: float | None = None  # the last new override read (no receiver is fitted)
    override_by: tuple[int, int] | None = None  # who wrote the last override (sysid, compid)
    #: channel -> PWM us: what the channels read (``RC_Channel::radio_in``), from the
    #: overrides at each ``read_radio`` (``rc_input`` scheduled); kept when an override is
    #: released or expires, as Rover keeps it without a receiver
    radio_in: dict[int, int] = field(default_factory=dict)
    radio_by: tuple[int, int] | None = None  # who wrote the overrides read last
    gcs_last_seen_s: float | None = None
    failsafe_bits: int = 0
    failsafe_triggered: int = 0
    failsafe_start_s: float = 0.0
    #: the last ``update``'s time (the failsafes were judged up to it)
    failsafe_checked_s: float = -math.inf
    #: the radio failsafe's conditions, oldest first (``RADIO_LOSSES_KEPT`` at most)
    radio_losses: list[RadioLoss] = field(default_factory=list)
    #: where the vessel is, as its AHRS would say (set by the endpoint from the truth)
    pose: Pose = AT_ORIGIN
    #: the navigation target in GUIDED, RTL and LOITER
    nav: NavTarget = STOP
    #: DO_CHANGE_SPEED, until the mode changes (``set_desired_speed``)
    speed_mps: float | None = None
    #: AUTO on a route: (mission version, item) of the leg in ``nav``; the waypoint just
    #: reached, and the (version, item) whose leg starts there
    _leg_key: tuple[int, int] | None = None
    _next_origin: tuple[tuple[int, int], tuple[float, float]] | None = None
    params: ParameterTable = field(init=False)
    mission: MissionStore = field(init=False)

    def __post_init__(self) -> None:
        c = self.config
        self.mission = MissionStore(c.home)
        if c.route:
            self.mission.replace(list(c.route))
        self.params = ParameterTable(
            {
                "SYSID_THISMAV": c.sysid,
                "USV_MAX_SURGE_N": c.max_surge_force_n,
                "USV_MAX_YAW_NM": c.max_yaw_moment_nm,
                **dict(c.streams),
            },
            dict(c.params),
        )
        #: channel -> (the table, its version, its RC range), as _rc_range read them
        self._rc_ranges: dict[int, tuple[ParameterTable, int, tuple[int, int, int, int]]] = {}
        self._neutral_read: tuple[ParameterTable, int, tuple[int, int], bool] | None = None
        #: (the table, what applied_fractions came from, its answer) without main-loop ticks
        self._applied_read: (
            tuple[ParameterTable, tuple[int, int, int, int, int], tuple[float, float]] | None
        ) = None
        #: (the table, its version, MANUAL's mixing), as _mixing read it
        self._mixing_read: tuple[ParameterTable, int, Mixing] | None = None
        #: MOT_SLEWRATE's state: the last main-loop tick taken, and the (throttle %, steering
        #: cd) it set (``AP_MotorsUGV::_throttle_prev`` and the outputs until the next tick)
        self._motor_tick = -1
        self._motor_out = (0.0, 0.0)
        #: the (surge, yaw) fractions the hull got at the last tick, while the outputs tick
        self._hull_out = (0.0, 0.0)
        #: MOT_REV_DELAY's state per throttle output (the throttle, or left and right): the
        #: last throttle passed and its tick's time (``ReverseThrottle``)
        self._reverse_state = [(0.0, -math.inf), (0.0, -math.inf)]
        self._loop = LoopClock(int(self.params["SCHED_LOOP_RATE"]))  # read at boot
        #: ``Rover::read_radio``'s interval (0: every override read as it is handled), the
        #: last read taken, and whether an override came since (``has_new_overrides``)
        self._read_period_s = read_radio_period_s(c.rc_input, self._loop.rate_hz)
        self._read_index = -1
        self._new_overrides = False
        #: reading as Rover reads, ``Rover::gcs_failsafe_check``'s interval (else 0: the GCS
        #: failsafe judged as messages come), and the last GCS message heard at or before the
        #: check before the last one heard (what that check saw)
        self._check_period_s = (
            scheduler_task_period_s(GCS_FAILSAFE_CHECK_HZ, self._loop.rate_hz)
            if self._read_period_s > 0.0
            else 0.0
        )
        self._gcs_checked_seen_s: float | None = None

    @property
    def failsafe(self) -> bool:
        """A failsafe has acted and its condition lasts."""
        return self.failsafe_triggered != 0

    # ---- parameters -----------------------------------------------------------------------
    def parameters(self) -> list[tuple[str, float]]:
        return self.params.items()

    def _param_value(self, index: int) -> ParamValue:
        name = self.params.name_at(index)
        assert name is not None
        return ParamValue(
            name, self.params[name], index, len(self.params), self.params.is_integer(name)
        )

    def _param_index(self, name: str, index: int) -> int | None:
        if index >= 0:
            return index if self.params.name_at(index) is not None else None
        return self.params.index_of(name)

    def sysid_is_gcs(self, sysid: int) -> bool:
        """``GCS::sysid_is_gcs``: MAV_GCS_SYSID, or the range up to MAV_GCS_SYSID_HI."""
        return sysid_is_gcs(sysid, self.params["MAV_GCS_SYSID"], self.params["MAV_GCS_SYSID_HI"])

    # ---- the RC channels ------------------------------------------------------------------
    def _pwm(self, channel: int, stored: bool = False) -> int:
        """What the channel reads now (0: nothing, neutral): its reading at the last
        ``read_radio``, or with ``rc_input`` on arrival (or ``stored``) its override."""
        if self._read_period_s > 0.0 and not stored:
            return self.radio_in.get(channel, 0)
        held = self.overrides.get(channel)
        return 0 if held is None else held[0]

    def rc_pwms(self) -> tuple[int, ...]:
        """What channels 1-``RC_CHANNELS_REPORTED`` read now, PWM us (0: nothing read), as
        RC_CHANNELS reports them."""
        return tuple(self._pwm(channel) for channel in range(1, RC_CHANNELS_REPORTED + 1))

    def channel_in(self, channel: int, full: int, stored: bool = False) -> int:
        """The channel's control input now: its reading, or neutral (no receiver);
        ``stored``: its override's, read or not."""
        pwm = self._pwm(channel, stored)
        if pwm == 0:
            return 0
        return rc_control_in(pwm, *self._rc_range(channel), full)

    def _rc_range(self, channel: int) -> tuple[int, int, int, int]:
        """RCn_MIN, RCn_MAX, RCn_TRIM, RCn_DZ, read again only after a parameter changed (the
        channels are read several times a physics step)."""
        p = self.params
        cached = self._rc_ranges.get(channel)
        if cached is not None and cached[0] is p and cached[1] == p.version:
            return cached[2]
        rc = (
            int(p[f"RC{channel}_MIN"]),
            int(p[f"RC{channel}_MAX"]),
            int(p[f"RC{channel}_TRIM"]),
            int(p[f"RC{channel}_DZ"]),
        )
        self._rc_ranges[channel] = (p, p.version, rc)
        return rc

    @property
    def throttle(self) -> float:
        """Throttle in [-1, 1] as MANUAL sets the motors now, before their output stage
        (``AP_MotorsUGV::get_throttle``, what VFR_HUD reports)."""
        return self._manual_output()[0] / THROTTLE_HIGH

    def applied_fractions(self) -> tuple[float, float]:
        """(surge, yaw) in [-1, 1] of the hull's full force and moment, as MANUAL and the
        motors' output stage apply them now (``actuator_commands``)."""
        m = self._mixing()
        if m.ticks:
            return self._hull_out
        # kept per what they come from: asked for at every event and in every snapshot
        p = self.params
        key = (
            p.version,
            self.mode,
            self.failsafe_bits & FAILSAFE_THROTTLE,
            self._pwm(THROTTLE_CHANNEL),
            self._pwm(STEERING_CHANNEL),
        )
        kept = self._applied_read
        if kept is not None and kept[0] is p and kept[1] == key:
            return kept[2]
        throttle, steering = self._mode_input(m)
        out = self._outputs(m, throttle, steering, None)
        self._applied_read = (p, key, out)
        return out

    def _outputs(
        self, m: Mixing, throttle_pct: float, steering_cd: float, now_s: float | None
    ) -> tuple[float, float]:
        """(surge, yaw) fractions from the motors' input: the frame's output stage
        (``AP_MotorsUGV::output_regular`` / ``output_skid_steering``, ``output_throttle``);
        ``now_s``, a main-loop tick's time, also applies ``MOT_REV_DELAY``."""
        steering_cd = motor_steering(throttle_pct, steering_cd, m.skid)
        tick = now_s if m.reverse_delay_s > 0.0 else None
        if not m.skid:
            out = scaled_throttle(throttle_pct, m.throttle_min_pct, m.thrust_expo)
            if tick is not None:
                out = self._reverse(0, out, tick, m.reverse_delay_s)
            return out / THROTTLE_HIGH, steering_cd / STEERING_HIGH
        t, s = skid_mix(throttle_pct, steering_cd, m.thrust_asymmetry, m.steering_throttle_mix)
        if m.plain_skid_outputs:
            return t, s
        left, right = skid_motors(t, s, m.thrust_asymmetry)
        left = scaled_throttle(left * THROTTLE_HIGH, m.throttle_min_pct, m.thrust_expo)
        right = scaled_throttle(right * THROTTLE_HIGH, m.throttle_min_pct, m.thrust_expo)
        if tick is not None:
            left = self._reverse(0, left, tick, m.reverse_delay_s)
            right = self._reverse(1, right, tick, m.reverse_delay_s)
        # each motor gives half the hull's force; their difference, its moment
        return (left + right) / (2 * THROTTLE_HIGH), (left - right) / (2 * THROTTLE_HIGH)

    def _reverse(self, output: int, throttle_pct: float, now_s: float, delay_s: float) -> float:
        """One throttle output through ``MOT_REV_DELAY`` at the tick ``now_s``."""
        last, when = self._reverse_state[output]
        out, last, when = reverse_delayed(throttle_pct, last, when, now_s, delay_s)
        self._reverse_state[output] = (last, when)
        return out

    @property
    def skid(self) -> bool:
        """A skid-steering boat (``SERVO1_FUNCTION`` and ``SERVO3_FUNCTION`` the left and right
        throttles), else one with a steering servo."""
        return self._mixing().skid

    def _mixing(self) -> Mixing:
        """MANUAL's mixing parameters, read again only after a parameter changed (they are
        read several times a physics step)."""
        p = self.params
        read = self._mixing_read
        if read is not None and read[0] is p and read[1] == p.version:
            return read[2]
        mixing = Mixing(
            int(p["PILOT_STEER_TYPE"]),
            skid_steering((int(p["SERVO1_FUNCTION"]), int(p["SERVO3_FUNCTION"]))),
            p["MOT_SLEWRATE"],
            p["MOT_THR_MAX"],
            p["MOT_THR_MIN"],
            p["MOT_THST_EXPO"],
            p["MOT_THST_ASYM"],
            p["MOT_STR_THR_MIX"],
            p["MOT_REV_DELAY"],
            p["MANUAL_STR_EXPO"],
        )
        self._mixing_read = (p, p.version, mixing)
        return mixing

    def _readings(self, steer_type: int, stored: bool = False) -> tuple[float, float]:
        """(throttle %, steering cd) as the steer type reads the two channels (``stored``:
        their overrides, read or not)."""
        if steer_type == STEER_TWO_PADDLES:
            return paddles(
                self._norm_in(STEERING_CHANNEL, stored), self._norm_in(THROTTLE_CHANNEL, stored)
            )
        return (
            float(self.channel_in(THROTTLE_CHANNEL, THROTTLE_HIGH, stored)),
            float(self.channel_in(STEERING_CHANNEL, STEERING_HIGH, stored)),
        )

    def _motor_input(self, m: Mixing) -> tuple[float, float]:
        """MANUAL's (throttle %, steering cd) from the channels now, as it sets the motors
        before the slew (``ModeManual::update``): the steer type's mixing
        (``sitl.autopilot.channels.manual_pilot``), the steering through ``MANUAL_STR_EXPO``'s
        curve, and the throttle within ``MOT_THR_MAX`` (``AP_MotorsUGV::set_throttle``). In
        the radio failsafe's condition none (``Mode::get_pilot_input``: no RC input, no
        throttle and centred steering)."""
        if self.failsafe_bits & FAILSAFE_THROTTLE:
            return 0.0, 0.0
        throttle, steering = manual_pilot(*self._readings(m.steer_type), m.steer_type, m.skid)
        if m.steering_expo != 0.0:
            steering = STEERING_HIGH * input_expo(steering / STEERING_HIGH, m.steering_expo)
        limit = m.throttle_max_pct
        return max(-limit, min(limit, throttle)), steering

    def _mode_input(self, m: Mixing) -> tuple[float, float]:
        """The mode's (throttle %, steering cd) for the motors, before the slew: MANUAL's from
        the channels; none in HOLD (``ModeHold::update``) and in the other modes whose
        thrust the hull takes (the navigation's is kinematic, ``sitl.run``)."""
        if self.mode == RoverMode.MANUAL:
            return self._motor_input(m)
        return 0.0, 0.0

    def _norm_in(self, channel: int, stored: bool = False) -> float:
        pwm = self._pwm(channel, stored)
        if pwm == 0:
            return 0.0
        return rc_norm_input_dz(pwm, *self._rc_range(channel))

    def _manual_output(self) -> tuple[float, float]:
        """(throttle %, steering cd) the motors take, after the slew, with the steering the
        frame's motors apply."""
        m = self._mixing()
        if m.ticks:
            throttle, steering = self._motor_out
        else:
            throttle, steering = self._mode_input(m)
        return throttle, motor_steering(throttle, steering, m.skid)

    # ---- the main loop's motor output (MOT_SLEWRATE) ------------------------------------
    def step_motors(self, t_s: float) -> None:
        """The main loop's ticks up to ``t_s`` (``SCHED_LOOP_RATE``, from boot), each moving the
        throttle at most ``MOT_SLEWRATE`` x its period towards the mode's and applying the
        reversal delay (``MOT_REV_DELAY``); nothing when both are off. Ticks that pass without
        a call (the inputs unchanged) are taken at once."""
        m = self._mixing()
        if not m.ticks:
            return
        loop = self._loop
        k = math.floor((t_s - loop.anchor_s + SAME_INSTANT_S) / loop.period_s)
        ticks = k - self._motor_tick
        if ticks <= 0:
            return
        self._motor_tick = k
        rate = m.slew_pct_per_s
        step_pct = rate * loop.period_s * ticks
        if not self.armed:
            # AP_MotorsUGV::output: disarmed, the throttle is zero before the slew, which still
            # moves _throttle_prev, and the outputs sit at trim: no thrust at once. The
            # reversal delay is not passed an output (output_regular's disarmed branch)
            held = slew_limited(0.0, self._motor_out[0], step_pct) if rate > 0.0 else 0.0
            self._motor_out, self._hull_out = (held, 0.0), (0.0, 0.0)
            return
        throttle, steering = self._mode_input(m)
        if rate > 0.0:
            limited = slew_limited(throttle, self._motor_out[0], step_pct)
            if (
                self.mode == RoverMode.MANUAL
                and reverses_steering(m.steer_type)
                and (throttle < 0.0) != (limited < 0.0)
            ):
                steering = -steering  # Mode::get_pilot_desired_steering_and_throttle
            throttle = limited
        self._motor_out = (throttle, steering)
        self._hull_out = self._outputs(m, throttle, steering, loop.anchor_s + k * loop.period_s)

    def motors_due_s(self) -> float:
        """The next main-loop tick while the slew or the reversal delay is on (the outputs
        change only on ticks), else never."""
        if not self._mixing().ticks:
            return math.inf
        return self._loop.anchor_s + (self._motor_tick + 1) * self._loop.period_s

    def _set_override(self, channel: int, pwm: int, t_s: float) -> None:
        """``RC_Channel::set_override``: 0 releases; any write is new RC input, read at the
        next ``read_radio`` (the reads due up to ``t_s`` come first: the task runs before the
        GCS's in a tick), or at once with ``rc_input`` on arrival."""
        self.read_radio(t_s)
        if pwm == 0:
            self.overrides.pop(channel, None)
        else:
            self.overrides[channel] = (pwm, t_s)
        if self._read_period_s > 0.0:
            self._new_overrides = True
        else:
            self.last_rc_input_s = t_s

    # ---- Rover::read_radio (rc_input scheduled) -------------------------------------------
    def read_radio(self, t_s: float) -> bool:
        """The reads of the RC input due up to ``t_s`` (``Rover::read_radio``,
        ``sitl.autopilot.rcin``); whether one took a new override. Only the first after a new
        override changes anything (``RC_Channels::read_input``): each channel with an override
        in force reads it (``RC_Channel::update``); a released or expired one keeps its last
        reading. A read that found one is valid RC input (``failsafe.last_valid_rc_ms``)."""
        period = self._read_period_s
        if period <= 0.0:
            return False
        anchor = self._loop.anchor_s
        k = read_radio_index(t_s, period, anchor)
        if k <= self._read_index:
            return False
        first = self._read_index + 1
        self._read_index = k
        if not self._new_overrides:
            return False
        self._new_overrides = False
        read_s = anchor + first * period
        lifetime = self.params["RC_OVERRIDE_TIME"]
        read = False
        for channel, (pwm, since) in self.overrides.items():
            if lifetime > 0.0 and read_s - since > lifetime:
                continue  # RC_Channel::has_override: expired
            self.radio_in[channel] = pwm
            read = True
        if read:
            self.radio_by = self.override_by
            self.last_rc_input_s = read_s
            self.counters["rc_reads"] += 1
            if (
                self.failsafe_bits & FAILSAFE_THROTTLE
                and self._pwm(THROTTLE_CHANNEL) >= self.params["FS_THR_VALUE"]
            ):
                # Rover::radio_failsafe_check right after the read: valid input again
                self._radio_regained(read_s)
        return True

    def read_radio_due_s(self) -> float:
        """The next read that will change the channels (an override waits for it), else
        never."""
        if not self._new_overrides:
            return math.inf
        return self._loop.anchor_s + (self._read_index + 1) * self._read_period_s

    # ---- what the vessel's actuators do -------------------------------------------------
    def actuator_commands(self) -> tuple[float, float]:
        """(surge force N, yaw moment N m) applied now, armed: the channels in MANUAL, the
        slew to none in HOLD; zero in the modes that navigate (``sitl.run`` takes their speed
        and turn rate instead)."""
        if self.armed and (
            self.mode == RoverMode.MANUAL or not (self.navigates or self.follows_path)
        ):
            surge, yaw = self.applied_fractions()
            return surge * self.config.max_surge_force_n, yaw * self.config.max_yaw_moment_nm
        return 0.0, 0.0

    def output_source(self, companion: tuple[int, int]) -> OutputSource:
        """Who sets ``actuator_commands`` (or the navigation's) now; ``companion``: its
        (sysid, compid)."""
        if self.navigates or self.follows_path:
            return OutputSource.OTHER
        if not (self.armed and self.mode == RoverMode.MANUAL):
            return OutputSource.NONE
        if self.failsafe_bits & FAILSAFE_THROTTLE:
            return OutputSource.NONE  # MANUAL takes no input (``_motor_input``)
        pwms = (self._pwm(THROTTLE_CHANNEL), self._pwm(STEERING_CHANNEL))
        if pwms[0] == 0 and pwms[1] == 0:
            return OutputSource.NONE
        by = self.radio_by if self._read_period_s > 0.0 else self.override_by
        if pwms[0] != 0 and pwms[1] != 0 and by == companion:
            return OutputSource.NEUTRAL if self._reads_neutral(pwms) else OutputSource.COMPANION
        return OutputSource.OTHER

    def _reads_neutral(self, pwms: tuple[int, int]) -> bool:
        """Whether the throttle and steering PWMs read as no input on their channels; the last
        answer is kept until the PWMs or a parameter change (``output_source`` asks at every
        event; the channels change only when a setpoint is taken)."""
        p = self.params
        kept = self._neutral_read
        if kept is not None and kept[0] is p and kept[1] == p.version and kept[2] == pwms:
            return kept[3]
        neutral = (
            rc_control_in(pwms[0], *self._rc_range(THROTTLE_CHANNEL), THROTTLE_HIGH) == 0
            and rc_control_in(pwms[1], *self._rc_range(STEERING_CHANNEL), STEERING_HIGH) == 0
        )
        self._neutral_read = (p, p.version, pwms, neutral)
        return neutral

    @property
    def follows_route(self) -> bool:
        """Armed in AUTO with waypoints to sail (they replace a scripted path)."""
        return self.armed and self.mode == RoverMode.AUTO and self.mission.has_route()

    @property
    def follows_path(self) -> bool:
        """Armed in AUTO on the scripted (u, r) path: the paper's leader."""
        return (
            self.armed
            and self.mode == RoverMode.AUTO
            and self.config.has_path
            and not self.mission.has_route()
        )

    def waypoint_reached(self) -> list[Action]:
        """Navigation reached the current item: MISSION_ITEM_REACHED, and on to the next."""
        seq = self.mission.advance()
        if seq is None:
            return []
        self.counters["waypoints_reached"] += 1
        return [MissionSend(Send("reached", (0, 0), seq=seq), everyone=True)]

    # ---- time ---------------------------------------------------------------------------
    def update(self, t_s: float) -> list[Action]:
        """Advance timers to t_s: override expiry, then the radio and GCS failsafes."""
        p = self.params
        lifetime = p["RC_OVERRIDE_TIME"]
        if lifetime > 0.0:
            for channel, (_, since) in list(self.overrides.items()):
                if t_s - since > lifetime:
                    del self.overrides[channel]
                    self.counters["overrides_expired"] += 1
        bits = 0
        since_s = t_s
        if p["FS_THR_ENABLE"] != 0:
            lost, since_s = self._radio_lost(t_s)
            if lost:
                bits |= FAILSAFE_THROTTLE
        self._note_radio_loss(bool(bits & FAILSAFE_THROTTLE), since_s, t_s)
        if p["FS_GCS_ENABLE"] != 0:
            lost, gcs_since_s = self._gcs_lost(t_s)
            if lost:
                since_s = min(since_s, gcs_since_s) if bits else gcs_since_s
                bits |= FAILSAFE_GCS
        out = self._failsafe_trigger(bits, t_s, since_s)
        self.failsafe_checked_s = max(self.failsafe_checked_s, t_s)
        out.extend(MissionSend(send) for send in self.mission.update(t_s))
        return out

    def _radio_lost(self, t_s: float) -> tuple[bool, float]:
        """``Rover::radio_failsafe_check`` as of ``t_s``: whether the radio counts as lost,
        and from when a condition that begins now began. Lost: no valid RC input for more
        than ``RC_FS_TIMEOUT`` (``millis() - failsafe.last_valid_rc_ms``), or the throttle
        channel reading below ``FS_THR_VALUE`` (0 before any override was read). Reading as
        Rover reads (``rc_input`` scheduled) the check runs after each 50 Hz read
        (``Rover::read_radio``), so a condition begins on a read: the first more than the
        timeout after the last valid input, unless a new override is read by then. On
        arrival it is judged at ``t_s``."""
        p = self.params
        last = self.last_rc_input_s
        low = self._pwm(THROTTLE_CHANNEL) < p["FS_THR_VALUE"]
        period = self._read_period_s
        if period <= 0.0:
            return last is None or t_s - last > p["RC_FS_TIMEOUT"] or low, t_s
        anchor = self._loop.anchor_s
        k_now = read_radio_index(t_s, period, anchor)
        if k_now < 0:  # before the first read: nothing judged yet
            return bool(self.failsafe_bits & FAILSAFE_THROTTLE), t_s
        if last is None or low:
            return True, anchor + k_now * period
        onset = self._radio_onset_s(last)
        if onset > t_s + SAME_INSTANT_S or self.read_radio_due_s() <= onset + SAME_INSTANT_S:
            return False, t_s
        return True, onset

    def _radio_onset_s(self, last_input_s: float) -> float:
        """The first read more than ``RC_FS_TIMEOUT`` after valid input at ``last_input_s``."""
        return self._read_after_s(last_input_s + self.params["RC_FS_TIMEOUT"])

    def _heard_gcs(self, t_s: float) -> None:
        """A ground station's HEARTBEAT or setpoint at ``t_s``
        (``GCS::sysid_mygcs_last_seen_time_ms``). Reading as Rover reads, what the last check
        saw is kept while the message is newer than that check."""
        seen = self.gcs_last_seen_s
        if (
            seen is not None
            and self._check_period_s > 0.0
            and seen <= self._last_check_s(t_s) + SAME_INSTANT_S
        ):
            self._gcs_checked_seen_s = seen
        self.gcs_last_seen_s = t_s

    def _gcs_lost(self, t_s: float) -> tuple[bool, float]:
        """``Rover::gcs_failsafe_check`` as of ``t_s``: whether a GCS once heard has been
        silent for ``FS_GCS_TIMEOUT`` (never heard: never lost), and from when a condition
        that begins now began. Reading as Rover reads the check runs at 10 Hz, after the GCS
        task of its tick has handled what came: the condition begins at the first check at
        least the timeout after the last message, and ends at the first check after a new
        one. On arrival it is judged at ``t_s``."""
        timeout = self.params["FS_GCS_TIMEOUT"]
        seen = self.gcs_last_seen_s
        period = self._check_period_s
        if period <= 0.0:
            return seen is not None and t_s - seen >= timeout, t_s
        anchor = self._loop.anchor_s
        k = read_radio_index(t_s, period, anchor)
        if k < 0:  # before the first check
            return bool(self.failsafe_bits & FAILSAFE_GCS), t_s
        check_s = anchor + k * period
        if seen is not None and seen > check_s + SAME_INSTANT_S:
            seen = self._gcs_checked_seen_s  # heard since the last check: not judged yet
        if seen is None:
            return False, t_s
        onset = self._check_at_or_after_s(seen + timeout)
        return onset <= check_s + SAME_INSTANT_S, onset

    def _last_check_s(self, t_s: float) -> float:
        """The last ``gcs_failsafe_check`` at or before ``t_s`` (reading as Rover reads)."""
        return self._last_task_s(t_s, self._check_period_s)

    def _last_task_s(self, t_s: float, period_s: float) -> float:
        """The last run at or before ``t_s`` of a scheduler task every ``period_s`` from
        boot (a read of the RC input, a GCS check)."""
        anchor = self._loop.anchor_s
        return anchor + read_radio_index(t_s, period_s, anchor) * period_s

    def _check_at_or_after_s(self, t_s: float) -> float:
        """The first ``gcs_failsafe_check`` at or after ``t_s`` (reading as Rover reads)."""
        period = self._check_period_s
        anchor = self._loop.anchor_s
        return anchor + math.ceil((t_s - anchor - SAME_INSTANT_S) / period) * period

    def _read_after_s(self, t_s: float) -> float:
        """The first read of the RC input after ``t_s`` (``rc_input`` scheduled)."""
        period = self._read_period_s
        anchor = self._loop.anchor_s
        return anchor + (read_radio_index(t_s, period, anchor) + 1) * period

    def failsafe_due_s(self) -> float:
        """Reading as Rover reads: the next read or GCS check at which a failsafe can change
        without a message coming (the radio failsafe's condition begins, the GCS failsafe's
        begins or ends, or ``FS_TIMEOUT`` has passed over a condition:
        ``Rover::failsafe_trigger`` runs after every read and every check); else never."""
        period = self._read_period_s
        if period <= 0.0:
            return math.inf
        p = self.params
        last = self.last_rc_input_s
        due = math.inf
        if self.failsafe_bits == 0:
            if p["FS_THR_ENABLE"] != 0 and last is not None:
                due = self._radio_onset_s(last)
        elif self.failsafe_triggered == 0 and self._may_trigger():
            due = self._judge_after_s(self.failsafe_start_s + p["FS_TIMEOUT"])
        if due <= self.failsafe_checked_s + SAME_INSTANT_S:
            # judged there already and nothing changed: the next judgement judges again
            due = self._judge_after_s(self.failsafe_checked_s)
        return min(due, self._gcs_change_due_s())

    def _gcs_change_due_s(self) -> float:
        """The next GCS check that begins the GCS failsafe's condition (the first one the
        timeout after the last message) or ends it (the first after a new message), if it
        is still to be judged; else never."""
        seen = self.gcs_last_seen_s
        if self.params["FS_GCS_ENABLE"] == 0 or seen is None:
            return math.inf
        if self.failsafe_bits & FAILSAFE_GCS:
            due = self._check_at_or_after_s(seen)
        else:
            due = self._check_at_or_after_s(seen + self.params["FS_GCS_TIMEOUT"])
        return due if due > self.failsafe_checked_s + SAME_INSTANT_S else math.inf

    def _judge_after_s(self, t_s: float) -> float:
        """The first instant after ``t_s`` at which ``Rover::failsafe_trigger`` runs: a read
        (``radio_failsafe_check``, with ``FS_THR_ENABLE``) or a GCS check (with
        ``FS_GCS_ENABLE``), whichever comes first; never with both off."""
        p = self.params
        due = math.inf
        if p["FS_THR_ENABLE"] != 0:
            due = self._read_after_s(t_s)
        if p["FS_GCS_ENABLE"] != 0:
            due = min(due, self._check_at_or_after_s(t_s + 2.0 * SAME_INSTANT_S))
        return due

    def _may_trigger(self) -> bool:
        """``Rover::failsafe_trigger`` acts outside RTL, and outside HOLD unless ``FS_OPTIONS``
        bit 0 says so."""
        in_hold = self.mode == RoverMode.HOLD and not int(self.params["FS_OPTIONS"]) & 1
        return self.mode != RoverMode.RTL and not in_hold

    def _judged_s(self, t_s: float) -> float:
        """When the failsafes were last judged by ``t_s``, reading as Rover reads: the last
        read (with ``FS_THR_ENABLE``) or GCS check (with ``FS_GCS_ENABLE``) at or before it,
        whichever came last; else ``t_s``."""
        period = self._read_period_s
        if period <= 0.0:
            return t_s
        p = self.params
        last_read = self._last_task_s(t_s, period)
        if p["FS_GCS_ENABLE"] == 0:
            return last_read
        last_check = self._last_check_s(t_s)
        return last_check if p["FS_THR_ENABLE"] == 0 else max(last_read, last_check)

    def _note_radio_loss(self, lost: bool, since_s: float, t_s: float) -> None:
        """A condition that begins (at ``since_s``) or ends (at ``t_s``; reading as Rover
        reads, the read that took new input ends it, ``read_radio``)."""
        was = bool(self.failsafe_bits & FAILSAFE_THROTTLE)
        if lost and not was:
            self.counters["radio_losses"] += 1
            if len(self.radio_losses) < RADIO_LOSSES_KEPT:
                self.radio_losses.append(RadioLoss(self.last_rc_input_s, since_s))
        elif was and not lost:
            self._radio_regained(t_s)

    def _radio_regained(self, t_s: float) -> None:
        """The radio failsafe's condition ends at ``t_s``."""
        self.failsafe_bits &= ~FAILSAFE_THROTTLE
        if self.radio_losses and self.radio_losses[-1].to_s is None:
            self.radio_losses[-1].to_s = t_s

    def _failsafe_trigger(self, bits: int, t_s: float, since_s: float) -> list[Action]:
        """``Rover::failsafe_trigger`` over both events at once; a condition that begins now
        began at ``since_s``. Reading as Rover reads, ``FS_TIMEOUT`` is judged at the last
        read or GCS check by ``t_s``, and only when one came since the last update."""
        out: list[Action] = []
        old = self.failsafe_bits
        self.failsafe_bits = bits
        if old == 0 and bits != 0:
            self.failsafe_start_s = since_s
        if self.failsafe_triggered != 0 and bits == 0:
            names = _names(self.failsafe_triggered)
            out.append(StatusText(MAV.MAV_SEVERITY_INFO, f"{names} Failsafe Cleared"))
        self.failsafe_triggered &= bits
        p = self.params
        judged_s = self._judged_s(t_s)
        if (
            self.failsafe_triggered == 0
            and bits != 0
            and judged_s - self.failsafe_start_s > p["FS_TIMEOUT"] + SAME_INSTANT_S
            and self._may_trigger()
            # reading as Rover reads, only a read or check since the last update can act: a
            # mode entered after one is judged at the next (a GCS heard meanwhile may end it)
            and (self._read_period_s <= 0.0 or judged_s > self.failsafe_checked_s + SAME_INSTANT_S)
        ):
            self.failsafe_triggered = bits
            self.counters["failsafe"] += 1
            out.append(StatusText(MAV.MAV_SEVERITY_WARNING, f"{_names(bits)} Failsafe"))
            self.overrides.clear()
            continue_auto = self.mode == RoverMode.AUTO and (
                (bits & FAILSAFE_THROTTLE and p["FS_THR_ENABLE"] == 2)
                or (bits & FAILSAFE_GCS and p["FS_GCS_ENABLE"] == 2)
            )
            if continue_auto:
                out.append(StatusText(MAV.MAV_SEVERITY_WARNING, "Failsafe - Continuing Auto Mode"))
            else:
                out.extend(self._failsafe_action(int(p["FS_ACTION"]), t_s))
        return out

    def _failsafe_action(self, action: int, t_s: float) -> list[Action]:
        if action == 0:
            return []
        if action == 5:  # Terminate: disarm
            self._arm(False, t_s)
            return [StatusText(MAV.MAV_SEVERITY_INFO, "Disarmed")]
        # SmartRTL (3, 4) is not simulated: 3 falls through to RTL then Hold, 4 to Hold, as in
        # Rover when a mode cannot be entered; RTL (1) falls through to Hold without a home
        before = self.mode
        if action == 6:  # Loiter, else Hold (a boat can always loiter)
            self._set_mode(RoverMode.LOITER, t_s)
        elif action not in (1, 3) or not self._enter(RoverMode.RTL, t_s):
            self._set_mode(RoverMode.HOLD, t_s)
        return self._mode_text() if self.mode != before else []

    # ---- messages -----------------------------------------------------------------------
    def _addressed(self, target_system: int, target_component: int | None = None) -> bool:
        if target_system not in (0, self.config.sysid):
            return False
        return target_component is None or target_component in (0, self.config.compid)

    def _drop(self, reason: str) -> list[Action]:
        self.counters[f"dropped_{reason}"] += 1
        return []

    def _accepted_source(self, sysid: int) -> bool:
        """``GCS_MAVLINK::accept_packet``: MAV_OPTIONS bit 0 takes only GCS ids and our own."""
        if sysid == self.config.sysid or not int(self.params["MAV_OPTIONS"]) & 1:
            return True
        return self.sysid_is_gcs(sysid)

    def handle(self, msg: MAVLink_message, t_s: float) -> list[Action]:
        """React to one decoded message received at simulated time t_s."""
        kind = msg.get_type()
        src_sys, src_comp = msg.get_srcSystem(), msg.get_srcComponent()
        if not self._accepted_source(src_sys):
            return self._drop("not_gcs")
        if kind == "HEARTBEAT":
            if self.sysid_is_gcs(src_sys):
                self._heard_gcs(t_s)
            return []
        if kind == "REQUEST_DATA_STREAM":
            if msg.target_system not in (0, self.config.sysid):
                return self._drop("not_addressed")
            rate = float(msg.req_message_rate)
            return [StreamRequest(msg.req_stream_id, rate, msg.start_stop != 0)]
        if kind in ("PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"):
            return self._parameter_message(msg, kind)
        if kind == "FILE_TRANSFER_PROTOCOL":
            if not self._addressed(msg.target_system, msg.target_component):
                return self._drop("not_addressed")
            seq, session, opcode = _ftp_header(msg.payload)
            self.counters["ftp_refused"] += 1
            return [FtpNak((seq + 1) & 0xFFFF, session, opcode, src_sys, src_comp)]
        if kind in MISSION_MESSAGES:
            if not self._addressed(msg.target_system, msg.target_component):
                return self._drop("not_addressed")
            return self._mission_message(msg, kind, t_s)
        if kind in TARGET_MESSAGES:
            return self._guided_target(msg, kind, t_s)
        if kind == "MANUAL_CONTROL":
            source = (src_sys, src_comp)
            return self._manual_control(source, msg.target, int(msg.y), int(msg.z), t_s)
        if kind == "RC_CHANNELS_OVERRIDE":
            if not self._addressed(msg.target_system, msg.target_component):
                return self._drop("not_addressed")
            if not self.sysid_is_gcs(src_sys):
                return self._drop("not_gcs_setpoint")
            channels = [getattr(msg, f"chan{k}_raw") for k in range(1, 9)]
            return self._rc_override((src_sys, src_comp), channels, t_s)
        if kind not in ("COMMAND_LONG", "COMMAND_INT", "SET_MODE"):
            return self._drop("unhandled")
        if not self._addressed(msg.target_system, getattr(msg, "target_component", None)):
            return self._drop("not_addressed")
        if kind == "SET_MODE":
            result = self._request_mode(msg.custom_mode, t_s)
            # ArduPilot acks SET_MODE with COMMAND_ACK whose command is the message id (11).
            return [Ack(MAV.MAVLINK_MSG_ID_SET_MODE, result, src_sys, src_comp), *self._mode_text()]
        params = (msg.param1, msg.param2, msg.param3, msg.param4)
        location: tuple[int, int] | None = None
        if kind == "COMMAND_INT":
            if int(msg.frame) in GLOBAL_FRAMES:
                location = (int(msg.x), int(msg.y))
        elif int(msg.command) in LOCATION_COMMANDS:
            # ``try_command_long_as_command_int``: degrees in params 5 and 6
            location = (_deg_e7(msg.param5), _deg_e7(msg.param6))
        return self._command(msg.command, params, (src_sys, src_comp), t_s, location)

    def handle_manual_control(self, mc: ManualControl, t_s: float) -> list[Action]:
        """The fast path for MANUAL_CONTROL (the same checks as ``handle``)."""
        if not self._accepted_source(mc.src_system):
            return self._drop("not_gcs")
        source = (mc.src_system, mc.src_component)
        return self._manual_control(source, mc.target, mc.y, mc.z, t_s)

    def _manual_control(
        self, source: tuple[int, int], target: int, y: int, z: int, t_s: float
    ) -> list[Action]:
        """``GCS_MAVLINK_Rover::handle_manual_control``: only from a GCS id and aimed at us;
        y and z override the steering and throttle channels; the GCS counts as seen."""
        if not self.sysid_is_gcs(source[0]):
            return self._drop("not_gcs_setpoint")
        if target != self.config.sysid:
            return self._drop("not_addressed")
        if self.params["RC_OVERRIDE_TIME"] == 0.0:
            return self._drop("overrides_disabled")
        self._overwrite(t_s)
        for channel, axis in ((STEERING_CHANNEL, y), (THROTTLE_CHANNEL, z)):
            if axis != INT16_MAX and not -1000 <= axis <= 1000:
                self.counters["setpoint_axis_clamped"] += 1
            low = int(self.params[f"RC{channel}_MIN"])
            high = int(self.params[f"RC{channel}_MAX"])
            self._set_override(channel, axis_to_pwm(axis, low, high), t_s)
        self.override_by = source
        self._heard_gcs(t_s)
        self._count_setpoint()
        return []

    def _rc_override(
        self, source: tuple[int, int], channels: list[int], t_s: float
    ) -> list[Action]:
        """``GCS_MAVLINK::handle_rc_channels_override``, channels 1-8: UINT16_MAX leaves a
        channel alone, 0 releases it, anything else overrides it."""
        if self.params["RC_OVERRIDE_TIME"] == 0.0:
            return self._drop("overrides_disabled")
        self._overwrite(t_s)
        for channel, pwm in enumerate(channels, 1):
            if pwm != UINT16_MAX:
                self._set_override(channel, int(pwm), t_s)
        self.override_by = source
        self._heard_gcs(t_s)
        self._count_setpoint()
        return []

    def _overwrite(self, t_s: float) -> None:
        """A setpoint is about to be stored: one still unread (no ``read_radio`` since it
        came) is overwritten, and never acts."""
        self.read_radio(t_s)
        if self._new_overrides:
            self.counters["setpoints_unread"] += 1

    def _count_setpoint(self) -> None:
        if self.armed and self.mode == RoverMode.MANUAL:
            self.counters["setpoints"] += 1
            m = self._mixing()
            if m.skid and full_scale_sum(*self._readings(m.steer_type, stored=True)) > 1.0:
                self.counters["setpoints_scaled_back"] += 1
        else:
            self.counters["setpoints_not_manual"] += 1  # kept, acts once in MANUAL

    def _mission_message(self, msg: MAVLink_message, kind: str, t_s: float) -> list[Action]:
        peer = (msg.get_srcSystem(), msg.get_srcComponent())
        mission_type = int(getattr(msg, "mission_type", 0))
        m = self.mission
        if kind == "MISSION_COUNT":
            self.counters["mission_uploads"] += 1
            return _sends(m.on_count(peer, int(msg.count), mission_type, t_s))
        if kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            if int(msg.current) == 2:  # a guided point, not part of an upload
                return self._guided_item(_item(msg, kind), peer, t_s)
            return _sends(m.on_item(peer, int(msg.seq), mission_type, _item(msg, kind), t_s))
        if kind == "MISSION_REQUEST_LIST":
            return _sends(m.on_request_list(peer, mission_type))
        if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            legacy = kind == "MISSION_REQUEST"
            return _sends(m.on_request(peer, int(msg.seq), mission_type, legacy))
        if kind == "MISSION_CLEAR_ALL":
            return _sends(m.on_clear(peer, mission_type))
        if kind == "MISSION_SET_CURRENT":
            return _sends(m.on_set_current(peer, int(msg.seq)))
        return []  # MISSION_ACK: the end of a download

    def _parameter_message(self, msg: MAVLink_message, kind: str) -> list[Action]:
        if msg.target_system != self.config.sysid:
            return self._drop("not_addressed")
        if kind == "PARAM_REQUEST_LIST":
            return [self._param_value(k) for k in range(len(self.params))]
        index = -1 if kind == "PARAM_SET" else msg.param_index
        name = _param_id(msg.param_id)
        found = self._param_index(name, index)
        if found is None:
            return self._drop("unknown_parameter")
        if kind == "PARAM_REQUEST_READ":
            return [self._param_value(found)]
        why = self.params.set(name, float(msg.param_value))
        if why is None:
            self.counters["param_set"] += 1
            return [self._param_value(found), *stream_effect(name, self.params[name])]
        self.counters["param_set_refused"] += 1
        text = StatusText(MAV.MAV_SEVERITY_WARNING, f"Param write denied ({name}): {why}")
        return [self._param_value(found), text]

    def _mode_text(self) -> list[Action]:
        return [StatusText(MAV.MAV_SEVERITY_INFO, f"Mode {self.mode.name}")]

    def _set_mode(self, mode: RoverMode, t_s: float) -> None:
        if mode == self.mode:
            return
        self.mode = mode
        self.counters["mode_changes"] += 1
        self.speed_mps = None  # the navigation library starts again at its default speed
        self._leg_key = self._next_origin = None  # AUTO's first leg starts where the vessel is
        if mode == RoverMode.MANUAL:
            self.manual_since_s = t_s
        if mode == RoverMode.AUTO:
            self.mission_start_s = t_s
        if mode in (RoverMode.GUIDED, RoverMode.LOITER):
            self.nav = loiter_at(self.pose, t_s)  # a boat enters GUIDED loitering
        elif mode == RoverMode.RTL:
            north, east = self.home_ne()  # type: ignore[misc]  # _enter checked it
            self.nav = to_point(north, east, self._rtl_speed(), self.pose, t_s)
        else:
            self.nav = STOP

    def _enter(self, mode: RoverMode, t_s: float) -> bool:
        """``Rover::set_mode``: False when the mode cannot be entered now."""
        if mode == RoverMode.AUTO and not (self.config.has_path or self.mission.has_route()):
            return False  # Rover: no mission, no AUTO
        if mode == RoverMode.RTL and self.home_ne() is None:
            return False  # ModeRTL::_enter: no home, no RTL
        self._set_mode(mode, t_s)
        return True

    def _request_mode(self, custom_mode: float, t_s: float) -> int:
        number = int(custom_mode)
        if number != custom_mode or number not in [m.value for m in SUPPORTED_MODES]:
            return int(MAV.MAV_RESULT_DENIED)
        if not self._enter(RoverMode(number), t_s):
            return int(MAV.MAV_RESULT_DENIED)
        return int(MAV.MAV_RESULT_ACCEPTED)

    # ---- navigation (GUIDED, RTL, LOITER) -------------------------------------------------
    def home_ne(self) -> tuple[float, float] | None:
        """Home (mission item 0) in metres north/east of the datum; None while unknown."""
        home = self.mission.items[0]
        if home == HOME_UNKNOWN:
            return None
        return self._ne(home.lat_e7, home.lon_e7)

    def _ne(self, lat_e7: int, lon_e7: int) -> tuple[float, float]:
        return geodetic_to_ned(lat_e7 * 1e-7, lon_e7 * 1e-7, self.config.datum)

    def speed_default(self) -> float:
        """``Mode::get_speed_default``: WP_SPEED (a DO_CHANGE_SPEED overrides it)."""
        return self.speed_mps if self.speed_mps is not None else self.params["WP_SPEED"]

    def _rtl_speed(self) -> float:
        rtl = self.params["RTL_SPEED"]
        return rtl if rtl > 0.0 else self.speed_default()

    def limits(self) -> Limits:
        p = self.params
        return Limits(
            p["WP_RADIUS"],
            self.speed_default(),
            math.radians(p["ATC_STR_RAT_MAX"]),
            p["LOIT_RADIUS"],
            p["LOIT_SPEED_GAIN"],
        )

    @property
    def navigates(self) -> bool:
        """Armed in GUIDED, RTL or LOITER, or in AUTO on a route: ``navigate`` gives the
        vessel's speed and turn rate."""
        return self.armed and (self.mode in NAVIGATION_MODES or self.follows_route)

    def navigate(self, t_s: float) -> tuple[float, float, list[Action]]:
        """(surge speed, yaw rate) toward the navigation target from ``pose``, and what
        reaching it or its lapse says: GUIDED reports MISSION_ITEM_REACHED 0, RTL "Reached
        destination"; either way the boat loiters there. In AUTO: the route, leg by leg."""
        if self.mode == RoverMode.AUTO:
            return self._sail_route(t_s)
        out = steer(self.nav, self.pose, t_s, self.limits())
        actions: list[Action] = []
        if out.reached:
            self.counters["destinations_reached"] += 1
            if self.mode == RoverMode.GUIDED:
                actions.append(MissionSend(Send("reached", (0, 0), seq=0), everyone=True))
            else:
                actions.append(StatusText(MAV.MAV_SEVERITY_INFO, "Reached destination"))
            self.nav = loiter_at(self.pose, t_s)
        elif out.lapsed:
            self.counters["guided_targets_lapsed"] += 1
            actions.append(
                StatusText(MAV.MAV_SEVERITY_WARNING, "target not received last 3secs, stopping")
            )
            self.nav = loiter_at(self.pose, t_s)
        return out.speed_mps, out.yaw_rate_radps, actions

    def _sail_route(self, t_s: float) -> tuple[float, float, list[Action]]:
        """AUTO on a mission: the leg to the current waypoint by LOS guidance, on to the next
        once it is reached (MISSION_ITEM_REACHED on every link); stopped after the last
        (Rover's MIS_DONE_BEHAVE 0, hold in place). A leg starts at the waypoint just reached;
        the first leg of a mission, or after a jump (MISSION_SET_CURRENT) or a mode change,
        starts where the vessel is, as ``AR_WPNav`` sets its origin."""
        actions: list[Action] = []
        limits = self.limits()
        while self._route_leg(t_s):
            out = steer(self.nav, self.pose, t_s, limits)
            if not out.reached:
                return out.speed_mps, out.yaw_rate_radps, actions
            actions.extend(self.waypoint_reached())
            next_key = (self.mission.version, self.mission.current)
            self._next_origin = (next_key, (self.nav.north_m, self.nav.east_m))
        self.nav = STOP
        return 0.0, 0.0, actions

    def _route_leg(self, t_s: float) -> bool:
        """Put the leg to the current waypoint in ``nav`` (items that are not waypoints are
        passed over); False after the last."""
        m = self.mission
        while m.current < m.count:
            item = m.items[m.current]
            if item.command == MAV.MAV_CMD_NAV_WAYPOINT and item.frame in GLOBAL_FRAMES:
                break
            m.advance()
        else:
            return False
        key = (m.version, m.current)
        if key == self._leg_key:
            return True
        after = self._next_origin
        origin = after[1] if after is not None and after[0] == key else self.pose[:2]
        self._leg_key = key
        north, east = self._ne(item.lat_e7, item.lon_e7)
        self.nav = NavTarget(
            "wp", north, east, self.speed_default(), set_s=t_s,
            start_north_m=origin[0], start_east_m=origin[1],
        )  # fmt: skip
        return True

    def _guided_target(self, msg: MAVLink_message, kind: str, t_s: float) -> list[Action]:
        """SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT and SET_ATTITUDE_TARGET, as
        ``GCS_MAVLINK_Rover`` reads them: only in GUIDED, silently ignored otherwise."""
        if not self._addressed(msg.target_system, msg.target_component):
            return self._drop("not_addressed")
        if self.mode != RoverMode.GUIDED:
            return self._drop("target_not_guided")
        target: NavTarget | str | None
        if kind == "SET_ATTITUDE_TARGET":
            w, x, y, z = (float(v) for v in msg.q)
            target = attitude_target(
                int(msg.type_mask),
                (w, x, y, z),
                float(msg.body_yaw_rate),
                float(msg.thrust),
                self.speed_default(),
                t_s,
            )
        else:
            frame = int(msg.coordinate_frame)
            north: float | None
            east: float | None
            if kind == "SET_POSITION_TARGET_LOCAL_NED":
                if frame not in LOCAL_FRAMES:
                    return self._drop("target_frame")
                north, east = _local_position(frame, msg.x, msg.y, self.pose)
            else:
                if frame not in GLOBAL_FRAMES:
                    return self._drop("target_frame")
                if not _valid_latlon(msg.lat_int, msg.lon_int):
                    return self._drop("target_location")
                north, east = self._ne(msg.lat_int, msg.lon_int)
            request = PositionTarget(
                int(msg.type_mask), north, east, float(msg.vx), float(msg.vy),
                float(msg.yaw), float(msg.yaw_rate), frame in BODY_FRAMES,
            )  # fmt: skip
            target = position_target(request, self.pose, self.speed_default(), t_s)
        if target == "acc":
            self.counters["targets_refused"] += 1
            return [StatusText(MAV.MAV_SEVERITY_INFO, f"Ignoring {kind}; set ACC_IGNORE in mask")]
        if not isinstance(target, NavTarget):
            return self._drop("target_mask")
        self.nav = target
        self.counters["guided_targets"] += 1
        return []

    def _guided_item(
        self, item: MissionItem, reply_to: tuple[int, int], t_s: float
    ) -> list[Action]:
        """A MISSION_ITEM with current = 2 (``handle_guided_request``): go there in GUIDED."""
        ok = self.mode == RoverMode.GUIDED and item.frame in GLOBAL_FRAMES
        if ok:
            north, east = self._ne(item.lat_e7, item.lon_e7)
            self.nav = to_point(north, east, self.speed_default(), self.pose, t_s)
            self.counters["guided_targets"] += 1
        result = MAV.MAV_MISSION_ACCEPTED if ok else MAV.MAV_MISSION_ERROR
        return [MissionSend(Send("ack", reply_to, value=int(result)))]

    def _reposition(
        self,
        params: tuple[float, float, float, float],
        location: tuple[int, int] | None,
        t_s: float,
    ) -> int:
        """``handle_command_int_do_reposition``: a point to go to in GUIDED."""
        change_mode = int(params[1]) & REPOSITION_CHANGE_MODE
        if self.mode != RoverMode.GUIDED and not change_mode:
            return int(MAV.MAV_RESULT_DENIED)
        if location is None or location == (0, 0) or not _valid_latlon(*location):
            return int(MAV.MAV_RESULT_DENIED)
        if self.mode != RoverMode.GUIDED and not self._enter(RoverMode.GUIDED, t_s):
            return int(MAV.MAV_RESULT_FAILED)
        if params[0] > 0.0:
            self.speed_mps = params[0]
        north, east = self._ne(*location)
        self.nav = to_point(north, east, self.speed_default(), self.pose, t_s)
        self.counters["guided_targets"] += 1
        return int(MAV.MAV_RESULT_ACCEPTED)

    def _change_speed(self, speed_type: float, speed_mps: float) -> int:
        """MAV_CMD_DO_CHANGE_SPEED: ground (or air) speed for the navigating modes."""
        if int(speed_type) not in (0, 1):  # SPEED_TYPE_AIRSPEED, _GROUNDSPEED
            return int(MAV.MAV_RESULT_DENIED)
        if self.mode not in (*NAVIGATION_MODES, RoverMode.AUTO) or not speed_mps > 0.0:
            return int(MAV.MAV_RESULT_FAILED)
        self.speed_mps = speed_mps
        if self.nav.kind == "wp":
            self.nav = dataclasses.replace(self.nav, speed_mps=speed_mps)
        return int(MAV.MAV_RESULT_ACCEPTED)

    def _arm(self, arm: bool, t_s: float) -> None:
        if arm == self.armed:
            return
        self.armed = arm
        self.counters["arm_changes"] += 1
        if arm:
            self.manual_since_s = t_s
            self.mission_start_s = t_s

    def _command(
        self,
        cmd: int,
        params: tuple[float, float, float, float],
        reply_to: tuple[int, int],
        t_s: float,
        location: tuple[int, int] | None = None,
    ) -> list[Action]:
        """COMMAND_LONG and COMMAND_INT alike (``handle_command_int`` / ``_long``);
        ``location``: the command's (lat, lon) in 1e-7 degrees, where it has one."""

        def ack(result: int) -> Ack:
            return Ack(cmd, result, *reply_to)

        p1, p2 = params[0], params[1]
        if cmd == MAV.MAV_CMD_COMPONENT_ARM_DISARM:
            if p1 not in (0.0, 1.0):
                return [ack(MAV.MAV_RESULT_DENIED)]
            arm = p1 == 1.0
            self._arm(arm, t_s)
            text = StatusText(MAV.MAV_SEVERITY_INFO, "Armed" if arm else "Disarmed")
            return [ack(MAV.MAV_RESULT_ACCEPTED), text]
        if cmd == MAV.MAV_CMD_DO_SET_MODE:
            if not int(p1) & MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                return [ack(MAV.MAV_RESULT_DENIED)]
            before = self.mode
            result = self._request_mode(p2, t_s)
            texts = self._mode_text() if self.mode != before else []
            return [ack(result), *texts]
        if cmd in (MAV.MAV_CMD_DO_REPOSITION, MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH):
            before = self.mode
            if cmd == MAV.MAV_CMD_DO_REPOSITION:
                result = self._reposition(params, location, t_s)
            else:
                ok = self._enter(RoverMode.RTL, t_s)
                result = int(MAV.MAV_RESULT_ACCEPTED if ok else MAV.MAV_RESULT_FAILED)
            return [ack(result), *(self._mode_text() if self.mode != before else [])]
        if cmd == MAV.MAV_CMD_DO_CHANGE_SPEED:
            return [ack(self._change_speed(p1, p2))]
        if cmd == MAV.MAV_CMD_MISSION_START:
            # Rover: starts the mission, i.e. AUTO (first/last item arguments unsupported)
            if p1 != 0.0 or p2 != 0.0:
                return [ack(MAV.MAV_RESULT_DENIED)]
            before = self.mode
            ok = self._enter(RoverMode.AUTO, t_s)
            result = int(MAV.MAV_RESULT_ACCEPTED if ok else MAV.MAV_RESULT_FAILED)
            return [ack(result), *(self._mode_text() if self.mode != before else [])]
        if cmd == MAV.MAV_CMD_DO_SET_MISSION_CURRENT:
            if not 0 <= int(p1) < self.mission.count:
                return [ack(MAV.MAV_RESULT_DENIED)]
            self.mission.on_set_current(reply_to, int(p1))
            return [ack(MAV.MAV_RESULT_ACCEPTED)]
        if cmd == MAV.MAV_CMD_SET_MESSAGE_INTERVAL:
            name = _message_name(p1)
            if name is None:
                return [ack(MAV.MAV_RESULT_DENIED)]
            if p2 == 0:
                interval: float | None = None
            elif p2 < 0:
                interval = float("inf")
            else:
                interval = p2 * 1e-6
            return [ack(MAV.MAV_RESULT_ACCEPTED), SetInterval(name, interval)]
        if cmd == MAV.MAV_CMD_REQUEST_MESSAGE:
            if p1 == MAV.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
                return [ack(MAV.MAV_RESULT_ACCEPTED), SendVersion(int(CAPABILITIES))]
            name = _message_name(p1)
            if name is None:
                return [ack(MAV.MAV_RESULT_DENIED)]
            return [ack(MAV.MAV_RESULT_ACCEPTED), SendOnce(name)]
        if cmd == MAV.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            return [ack(MAV.MAV_RESULT_ACCEPTED), SendVersion(int(CAPABILITIES))]
        self.counters["unsupported_commands"] += 1
        return [ack(MAV.MAV_RESULT_UNSUPPORTED)]

    # ---- what HEARTBEAT says --------------------------------------------------------------
    def base_mode(self) -> int:
        flags = MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self.mode == RoverMode.MANUAL:
            flags |= MAV.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        if self.mode in (RoverMode.AUTO, *NAVIGATION_MODES):  # ``is_autopilot_mode``
            flags |= MAV.MAV_MODE_FLAG_GUIDED_ENABLED
        if self.armed:
            flags |= MAV.MAV_MODE_FLAG_SAFETY_ARMED
        return int(flags)

    def system_status(self) -> int:
        if self.failsafe:
            return int(MAV.MAV_STATE_CRITICAL)
        if self.mode == RoverMode.HOLD:
            return int(MAV.MAV_STATE_STANDBY)
        return int(MAV.MAV_STATE_ACTIVE)


MISSION_MESSAGES = frozenset(
    (
        "MISSION_COUNT",
        "MISSION_ITEM_INT",
        "MISSION_ITEM",
        "MISSION_REQUEST_LIST",
        "MISSION_REQUEST_INT",
        "MISSION_REQUEST",
        "MISSION_CLEAR_ALL",
        "MISSION_SET_CURRENT",
        "MISSION_ACK",
    )
)


def _item(msg: MAVLink_message, kind: str) -> MissionItem:
    """A received MISSION_ITEM_INT (or legacy MISSION_ITEM, degrees as floats)."""
    if kind == "MISSION_ITEM":
        lat, lon = round(msg.x * 1e7), round(msg.y * 1e7)
    else:
        lat, lon = int(msg.x), int(msg.y)
    params = (float(msg.param1), float(msg.param2), float(msg.param3), float(msg.param4))
    return MissionItem(
        int(msg.command), int(msg.frame), lat, lon, float(msg.z), params, int(msg.autocontinue)
    )


def _names(bits: int) -> str:
    return "/".join(name for bit, name in FAILSAFE_NAMES.items() if bits & bit)


def _ftp_header(payload: list[int] | bytes) -> tuple[int, int, int]:
    """(seq, session, opcode) of a MAVLink FTP payload."""
    data = bytes(payload)
    return data[0] | data[1] << 8, data[2], data[3]


def _param_id(raw: str | bytes) -> str:
    text = raw.decode("ascii", "replace") if isinstance(raw, bytes) else raw
    return text.split("\x00", 1)[0]


_TELEMETRY_IDS: dict[int, str] = {
    getattr(MAV, f"MAVLINK_MSG_ID_{name}"): name for name in TELEMETRY_MESSAGES
}


def _message_name(msg_id: float) -> str | None:
    """The telemetry message a SET_MESSAGE_INTERVAL / REQUEST_MESSAGE names, if we stream it."""
    if msg_id != int(msg_id):
        return None
    return _TELEMETRY_IDS.get(int(msg_id))


def _local_position(frame: int, x: float, y: float, pose: Pose) -> tuple[float, float]:
    """A local position target in metres north/east of the datum, as Rover reads each frame:
    LOCAL_NED about the EKF origin, LOCAL_OFFSET_NED about the vessel, BODY frames rotated by
    its heading."""
    if frame in BODY_FRAMES:
        c, s = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
        return pose.north_m + x * c - y * s, pose.east_m + x * s + y * c
    if frame == MAV.MAV_FRAME_LOCAL_OFFSET_NED:
        return pose.north_m + x, pose.east_m + y
    return float(x), float(y)


def _valid_latlon(lat_e7: int, lon_e7: int) -> bool:
    """``check_latlng``."""
    return abs(lat_e7) <= 900_000_000 and abs(lon_e7) <= 1_800_000_000


def stream_effect(name: str, rate_hz: float) -> list[StreamRequest]:
    """What setting parameter ``name`` does at once to the streams: an SRn_ group's rate on its
    link (``sitl.autopilot.params.STREAM_PORTS``), nothing for any other parameter."""
    for port, link in STREAM_PORTS.items():
        for group, stream_id in STREAM_GROUPS.items():
            if name == stream_parameter(port, group):
                return [StreamRequest(stream_id, rate_hz, rate_hz > 0.0, link)]
    return []


def _sends(sends: list[Send]) -> list[Action]:
    return [MissionSend(x) for x in sends]


def _deg_e7(degrees: float) -> int:
    return round(float(degrees) * 1e7) if math.isfinite(degrees) else 0
