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
- **Failsafes** (``Rover::radio_failsafe_check``, ``Rover::gcs_failsafe_check``,
  ``Rover::failsafe_trigger``): the radio failsafe (``FS_THR_ENABLE``) when no RC input or new
  override came for ``RC_FS_TIMEOUT``; the GCS failsafe (``FS_GCS_ENABLE``) when a GCS id once
  seen (HEARTBEAT, MANUAL_CONTROL, RC_CHANNELS_OVERRIDE) was silent for ``FS_GCS_TIMEOUT``. A
  condition that lasts ``FS_TIMEOUT`` outside HOLD (and RTL) triggers ``FS_ACTION`` and clears
  the overrides; RTL, SmartRTL and Loiter, not simulated, fall through to HOLD as they do in
  Rover when the mode cannot be entered.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field

from pymavlink.dialects.v20.ardupilotmega import MAVLink_message

from sitl.autopilot.params import ParameterTable
from sitl.autopilot.streams import TELEMETRY_MESSAGES
from usvlink.mavlink.codec import (
    INT16_MAX,
    MAV,
    UINT16_MAX,
    ManualControl,
    RoverMode,
)

SUPPORTED_MODES = (RoverMode.MANUAL, RoverMode.HOLD, RoverMode.AUTO, RoverMode.GUIDED)

#: Rover's RC channels: steering on RC1, throttle on RC3 (``RCMAP_ROLL`` / ``RCMAP_THROTTLE``).
STEERING_CHANNEL = 1
THROTTLE_CHANNEL = 3
#: What ``get_control_in`` returns at full deflection: centidegrees (SERVO_MAX), percent.
STEERING_HIGH = 4500
THROTTLE_HIGH = 100
#: Failsafe event bits (``Rover.h`` FAILSAFE_EVENT_*), and the words Rover's texts use.
FAILSAFE_THROTTLE = 1
FAILSAFE_GCS = 2
FAILSAFE_NAMES = {FAILSAFE_THROTTLE: "Radio", FAILSAFE_GCS: "GCS"}
#: MAV_PROTOCOL_CAPABILITY bits this autopilot honestly has.
CAPABILITIES = (
    MAV.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | MAV.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | MAV.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
)
#: MAVLink FTP (``FILE_TRANSFER_PROTOCOL``): the NAK opcode and "unknown command".
FTP_NAK = 129
FTP_ERROR_UNKNOWN_COMMAND = 7


@dataclass(frozen=True)
class AutopilotConfig:
    sysid: int
    max_surge_force_n: float
    max_yaw_moment_nm: float
    has_mission: bool  # a prescribed path for AUTO (the global leader)
    params: tuple[tuple[str, float], ...] = ()  # the vessel's parameter file (checked)
    compid: int = 1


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
    stream_id: int
    rate_hz: float
    start: bool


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


Action = (
    Ack | SendOnce | SetInterval | StreamRequest | StatusText | ParamValue | SendVersion | FtpNak
)


def rc_control_in(pwm: int, low: int, high: int, trim: int, dead_zone: int, full: int) -> int:
    """An RC channel's input as ArduPilot reads it (``RC_Channel::pwm_to_angle_dz_trim``):
    constrained to [low, high], 0 within ``dead_zone`` of ``trim``, else scaled to +-``full``
    with C's integer division (towards zero)."""
    r = max(low, min(high, pwm))
    top, bottom = trim + dead_zone, trim - dead_zone
    if r > top and high != top:
        num, den = full * (r - top), high - top
    elif r < bottom and bottom != low:
        num, den = full * (r - bottom), bottom - low
    else:
        return 0
    return int(math.copysign(abs(num) // den, num))


def axis_to_pwm(value: int, low: int, high: int) -> int:
    """A MANUAL_CONTROL axis onto a channel's range (``GCS_MAVLINK::manual_override``, offset
    1000, scaler 2000); INT16_MAX releases the channel (0)."""
    if value == INT16_MAX:
        return 0
    return int(low + (high - low) * (value + 1000) / 2000)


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
    last_rc_input_s: float | None = None  # the last new override (no receiver is fitted)
    gcs_last_seen_s: float | None = None
    failsafe_bits: int = 0
    failsafe_triggered: int = 0
    failsafe_start_s: float = 0.0
    params: ParameterTable = field(init=False)

    def __post_init__(self) -> None:
        c = self.config
        self.params = ParameterTable(
            {
                "SYSID_THISMAV": c.sysid,
                "USV_MAX_SURGE_N": c.max_surge_force_n,
                "USV_MAX_YAW_NM": c.max_yaw_moment_nm,
            },
            dict(c.params),
        )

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
        low = int(self.params["MAV_GCS_SYSID"])
        high = int(self.params["MAV_GCS_SYSID_HI"])
        if high >= low:
            return low <= sysid <= high
        return sysid == low

    # ---- the RC channels ------------------------------------------------------------------
    def channel_in(self, channel: int, full: int) -> int:
        """The channel's control input now: its override, or neutral (no receiver)."""
        held = self.overrides.get(channel)
        if held is None or held[0] == 0:
            return 0
        p = self.params
        return rc_control_in(
            held[0],
            int(p[f"RC{channel}_MIN"]),
            int(p[f"RC{channel}_MAX"]),
            int(p[f"RC{channel}_TRIM"]),
            int(p[f"RC{channel}_DZ"]),
            full,
        )

    @property
    def throttle(self) -> float:
        """Throttle in [-1, 1] as the channel reads now (whole percent)."""
        return self.channel_in(THROTTLE_CHANNEL, THROTTLE_HIGH) / THROTTLE_HIGH

    @property
    def steering(self) -> float:
        """Steering in [-1, 1] as the channel reads now (centidegrees of 45 degrees)."""
        return self.channel_in(STEERING_CHANNEL, STEERING_HIGH) / STEERING_HIGH

    def _set_override(self, channel: int, pwm: int, t_s: float) -> None:
        """``RC_Channel::set_override``: 0 releases; any write is new RC input."""
        if pwm == 0:
            self.overrides.pop(channel, None)
        else:
            self.overrides[channel] = (pwm, t_s)
        self.last_rc_input_s = t_s

    # ---- what the vessel's actuators do -------------------------------------------------
    def actuator_commands(self) -> tuple[float, float]:
        """(surge force N, yaw moment N m) applied now: the channels, armed in MANUAL."""
        if self.armed and self.mode == RoverMode.MANUAL:
            return (
                self.throttle * self.config.max_surge_force_n,
                self.steering * self.config.max_yaw_moment_nm,
            )
        return 0.0, 0.0

    @property
    def follows_mission(self) -> bool:
        return self.armed and self.mode == RoverMode.AUTO and self.config.has_mission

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
        if p["FS_THR_ENABLE"] != 0:
            last = self.last_rc_input_s
            if last is None or t_s - last > p["RC_FS_TIMEOUT"]:
                bits |= FAILSAFE_THROTTLE
        seen = self.gcs_last_seen_s
        if p["FS_GCS_ENABLE"] != 0 and seen is not None and t_s - seen >= p["FS_GCS_TIMEOUT"]:
            bits |= FAILSAFE_GCS
        return self._failsafe_trigger(bits, t_s)

    def _failsafe_trigger(self, bits: int, t_s: float) -> list[Action]:
        """``Rover::failsafe_trigger`` over both events at once."""
        out: list[Action] = []
        old = self.failsafe_bits
        self.failsafe_bits = bits
        if old == 0 and bits != 0:
            self.failsafe_start_s = t_s
        if self.failsafe_triggered != 0 and bits == 0:
            names = _names(self.failsafe_triggered)
            out.append(StatusText(MAV.MAV_SEVERITY_INFO, f"{names} Failsafe Cleared"))
        self.failsafe_triggered &= bits
        p = self.params
        in_hold = self.mode == RoverMode.HOLD and not int(p["FS_OPTIONS"]) & 1
        if (
            self.failsafe_triggered == 0
            and bits != 0
            and t_s - self.failsafe_start_s > p["FS_TIMEOUT"]
            and not in_hold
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
        # RTL (1), SmartRTL (3, 4) and Loiter (6) are not simulated: as in Rover when they
        # cannot be entered, the action falls through to Hold (2)
        before = self.mode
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
                self.gcs_last_seen_s = t_s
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
        if kind == "MANUAL_CONTROL":
            return self._manual_control(src_sys, msg.target, int(msg.y), int(msg.z), t_s)
        if kind == "RC_CHANNELS_OVERRIDE":
            if not self._addressed(msg.target_system, msg.target_component):
                return self._drop("not_addressed")
            if not self.sysid_is_gcs(src_sys):
                return self._drop("not_gcs_setpoint")
            return self._rc_override([getattr(msg, f"chan{k}_raw") for k in range(1, 9)], t_s)
        if kind not in ("COMMAND_LONG", "COMMAND_INT", "SET_MODE"):
            return self._drop("unhandled")
        if not self._addressed(msg.target_system, getattr(msg, "target_component", None)):
            return self._drop("not_addressed")
        if kind == "SET_MODE":
            result = self._request_mode(msg.custom_mode, t_s)
            # ArduPilot acks SET_MODE with COMMAND_ACK whose command is the message id (11).
            return [Ack(MAV.MAVLINK_MSG_ID_SET_MODE, result, src_sys, src_comp), *self._mode_text()]
        params = (msg.param1, msg.param2, msg.param3, msg.param4)
        return self._command(msg.command, params, (src_sys, src_comp), t_s)

    def handle_manual_control(self, mc: ManualControl, t_s: float) -> list[Action]:
        """The fast path for MANUAL_CONTROL (the same checks as ``handle``)."""
        if not self._accepted_source(mc.src_system):
            return self._drop("not_gcs")
        return self._manual_control(mc.src_system, mc.target, mc.y, mc.z, t_s)

    def _manual_control(
        self, src_sys: int, target: int, y: int, z: int, t_s: float
    ) -> list[Action]:
        """``GCS_MAVLINK_Rover::handle_manual_control``: only from a GCS id and aimed at us;
        y and z override the steering and throttle channels; the GCS counts as seen."""
        if not self.sysid_is_gcs(src_sys):
            return self._drop("not_gcs_setpoint")
        if target != self.config.sysid:
            return self._drop("not_addressed")
        if self.params["RC_OVERRIDE_TIME"] == 0.0:
            return self._drop("overrides_disabled")
        for channel, axis in ((STEERING_CHANNEL, y), (THROTTLE_CHANNEL, z)):
            if axis != INT16_MAX and not -1000 <= axis <= 1000:
                self.counters["setpoint_axis_clamped"] += 1
            low = int(self.params[f"RC{channel}_MIN"])
            high = int(self.params[f"RC{channel}_MAX"])
            self._set_override(channel, axis_to_pwm(axis, low, high), t_s)
        self.gcs_last_seen_s = t_s
        self._count_setpoint()
        return []

    def _rc_override(self, channels: list[int], t_s: float) -> list[Action]:
        """``GCS_MAVLINK::handle_rc_channels_override``, channels 1-8: UINT16_MAX leaves a
        channel alone, 0 releases it, anything else overrides it."""
        if self.params["RC_OVERRIDE_TIME"] == 0.0:
            return self._drop("overrides_disabled")
        for channel, pwm in enumerate(channels, 1):
            if pwm != UINT16_MAX:
                self._set_override(channel, int(pwm), t_s)
        self.gcs_last_seen_s = t_s
        self._count_setpoint()
        return []

    def _count_setpoint(self) -> None:
        if self.armed and self.mode == RoverMode.MANUAL:
            self.counters["setpoints"] += 1
        else:
            self.counters["setpoints_not_manual"] += 1  # kept, acts once in MANUAL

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
            return [self._param_value(found)]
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
        if mode == RoverMode.MANUAL:
            self.manual_since_s = t_s
        if mode == RoverMode.AUTO:
            self.mission_start_s = t_s

    def _request_mode(self, custom_mode: float, t_s: float) -> int:
        number = int(custom_mode)
        if number != custom_mode or number not in [m.value for m in SUPPORTED_MODES]:
            return int(MAV.MAV_RESULT_DENIED)
        mode = RoverMode(number)
        if mode == RoverMode.AUTO and not self.config.has_mission:
            return int(MAV.MAV_RESULT_DENIED)
        self._set_mode(mode, t_s)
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
    ) -> list[Action]:
        """COMMAND_LONG and COMMAND_INT alike (``handle_command_int`` / ``_long``)."""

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
        if cmd == MAV.MAV_CMD_MISSION_START:
            # Rover: starts the mission, i.e. AUTO (first/last item arguments unsupported)
            if p1 != 0.0 or p2 != 0.0:
                return [ack(MAV.MAV_RESULT_DENIED)]
            before = self.mode
            result = self._request_mode(RoverMode.AUTO, t_s)
            return [ack(result), *(self._mode_text() if self.mode != before else [])]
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
        if self.mode in (RoverMode.AUTO, RoverMode.GUIDED):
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
