"""``usvlink control``: the companion computer of one vessel.

Telemetry in over MAVLink (ODOMETRY at the control rate: pose and body velocities on the
autopilot's clock), neighbour state and obstacle detections in over Zenoh
(``usvlink.companion.inputs``), the paper's controller on every fresh telemetry sample,
MANUAL_CONTROL setpoints out. The global leader's companion publishes its state, and its
autopilot runs the path in AUTO. Every companion feeds its autopilot setpoints at every sample,
neutral ones while it does not drive, as Rover's radio failsafe needs
(``usvlink.companion.rcfeed``). What to do without fresh data, and when the autopilot's clock
restarted, is the pure ``usvlink.companion.policy``.

``Companion`` is a context manager: it declares its publishers, liveliness token and
subscriptions on entry and undeclares every one of them on exit, after leaving the vessel safe.

In lockstep with the simulator (``usvlink control --lockstep``, what ``sitl fleet --lockstep``
starts) the companion runs on its telemetry's clock alone: before a sample at t it waits until
the simulator says it has published everything due up to t (``sim/lockstep/clock``), its
heartbeat and set-up requests follow the samples, arrivals are judged against the last
sample's time, and after the sample it says it is done (``sim/lockstep/<id>``), last of all
it does for that sample. A real autopilot never runs so: the flag is for simulation only.
"""

from __future__ import annotations

import logging
import math
import selectors
import time
from collections import Counter, deque
from collections.abc import Callable
from functools import lru_cache
from typing import Any

import numpy as np
import numpy.typing as npt
import zenoh

from usvlink.bus import keys
from usvlink.bus.codec import (
    DIAG_ENCODING,
    STATE_ENCODING,
    TICK_ENCODING,
    Detection,
    LockstepTick,
    ObstacleReport,
    VesselState,
    encode_diag,
    encode_state,
    encode_tick,
)
from usvlink.bus.lockstep import LockstepClock
from usvlink.companion.actuation import ActuationDelay
from usvlink.companion.autopilot_params import (
    AUDITED,
    CHANNEL_RANGES,
    channel_ranges,
    parameter_findings,
)
from usvlink.companion.fleettime import FleetTime
from usvlink.companion.inputs import NeighbourInputs
from usvlink.companion.judge import Limits, Verdict, judge_own_pose
from usvlink.companion.policy import (
    Action,
    LinkPolicy,
    LinkState,
    PolicyState,
    Sample,
    after,
    decide,
    judge_sample,
)
from usvlink.companion.rcfeed import SetpointFeed, feed_gap_s
from usvlink.companion.readback import READBACK_RATE_HZ, ReadBack, Report
from usvlink.companion.samplelog import SampleLog
from usvlink.control.build import follower_params
from usvlink.control.formation import (
    ControlOutput,
    VesselPose,
    follower_step,
    initial_state,
    no_obstacles,
)
from usvlink.control.prediction import (
    OWN_ACTING_KEPT,
    OWN_AHEAD_SAMPLES,
    predict_own_over,
    predict_pose,
)
from usvlink.control.sampling import (
    HOLD_JUDGED_FROM,
    RATE_JUDGED_EVERY_S,
    RATE_JUDGED_FROM,
    StampWindow,
    measured_rate_findings,
    radio_failsafe_warning,
    sampling_warnings,
    scaling_notes,
    setpoint_rate_warning,
)
from usvlink.geodesy import Datum, geodetic_to_ned, ned_to_geodetic
from usvlink.mavlink.ardupilot import axis_to_pwm
from usvlink.mavlink.codec import (
    MAV,
    UINT16_MAX,
    RoverMode,
    from_deg_e7,
    latency_tag,
    quaternion_yaw,
)
from usvlink.mavlink.link import AutopilotLink
from usvlink.numeric import AgeHistogram
from usvlink.resources import Closing
from usvlink.scenario import Scenario

log = logging.getLogger(__name__)

#: Set-up requests (origin, telemetry rate, arm and mode) repeat at this period until met.
SETUP_PERIOD_S = 0.2
#: PARAM_REQUEST_READ sent at most this often per parameter (one per set-up period) before
#: it is left unread
PARAM_ASKS_MAX = 25
#: The companion's own HEARTBEAT period.
HEARTBEAT_PERIOD_S = 1.0
#: SYSTEM_TIME's rate: the UTC offset followed as the autopilot's RTC is set or moves.
SYSTEM_TIME_RATE_HZ = 1.0
#: RC_CHANNELS is asked for again when none has come for this long (wall s)
READBACK_SILENT_S = 2.0
#: A change of the assumed hold is logged at INFO when it moves this fraction from the last
#: one logged so (at DEBUG otherwise).
HOLD_SAID_CHANGE = 0.25
#: Below this fraction of the wanted rate, the companion asks for the rate again.
RATE_SHORTFALL = 0.5
#: Loop latencies kept, and how many of the newest the diagnostics report on.
LATENCY_WINDOW = 2000
LATENCY_REPORTED = 400
#: how quickly the estimate of the companion's own time from a sample to its send follows
COMPUTE_GAIN = 0.05
#: Longest wait for a datagram before the loop looks at its timers again.
SELECT_TIMEOUT_S = 0.05
#: Consecutive samples beyond the allowed forward jump after which the jump is believed.
JUMP_CONFIRM_SAMPLES = 20
#: Wall seconds without telemetry after which the autopilot counts as silent: the companion
#: says so, keeps heartbeating and asks for its telemetry again until it returns.
TELEMETRY_SILENT_S = 1.0
#: In lockstep, the longest wall wait for the simulator's clock to reach a sample's time
#: before the sample is taken anyway (counted).
LOCKSTEP_WAIT_S = 2.0


class Companion(Closing):
    """The companion of one vessel, on an open MAVLink link and Zenoh session."""

    def __init__(
        self,
        scenario: Scenario,
        vessel_id: int,
        link: AutopilotLink,
        session: zenoh.Session,
        prefix: str,
        lockstep: bool = False,
        sample_log: SampleLog | None = None,
    ) -> None:
        self.scenario = scenario
        self.lockstep = lockstep
        #: where each control sample's timing is recorded (``sitl offline --timing-from``)
        self.sample_log = sample_log
        self.vessel = scenario.vessel(vessel_id)
        self.link = link
        self.session = session
        self.prefix = prefix
        self.cc = scenario.companion
        follower = self.vessel.follower
        self.is_leader = follower is None
        self.params = None if follower is None else follower_params(scenario, vessel_id)
        for key, what in scaling_notes(scenario, vessel_id):
            log.info("vessel %d: %s: %s", vessel_id, key, what)
        for key, why in sampling_warnings(scenario, vessel_id):
            log.warning("vessel %d: %s: %s", vessel_id, key, why)
        too_fast = setpoint_rate_warning(scenario) if follower is not None else None
        if too_fast is not None:
            log.warning("vessel %d: %s: %s", vessel_id, *too_fast)
        too_slow = radio_failsafe_warning(scenario)
        if too_slow is not None:
            log.warning("vessel %d: %s: %s", vessel_id, *too_slow)
        # arrivals were judged against the receiver's clock already (50 ms); at the sample, a
        # state may lead by as much as it may lag, when this companion is the one behind
        self.policy = LinkPolicy(
            self.cc.leader_max_age_s,
            self.cc.hold_last_s,
            self.cc.obstacle_max_age_s,
            max(self.cc.future_tolerance_s, self.cc.leader_max_age_s),
        )
        self.policy_state = PolicyState()
        self.limits = Limits(
            self.cc.max_position_m,
            self.cc.max_speed_mps,
            self.cc.max_yaw_rate_radps,
            self.cc.future_tolerance_s,
            self.cc.leader_max_age_s,
            self.cc.obstacle_max_age_s,
        )
        self.state = initial_state()
        self.seq = 0
        self.origin_offset: tuple[float, float] | None = None
        #: the autopilot's clock against UTC (SYSTEM_TIME): the bus's stamps are UTC
        self.fleet_time = FleetTime()
        self._rtc_unset_said = False
        self.last_sample_s: float | None = None
        self.output: ControlOutput | None = None
        self.samples = 0
        self.clock_restarts = 0
        self.telemetry_rejected: Counter[str] = Counter()
        self.controller_errors = 0
        self.samples_skipped = 0
        self._jump_run = 0
        self.started = False
        #: the setpoints' unbroken run, which Rover's radio failsafe judges
        #: (usvlink.companion.rcfeed): neutral ones whenever the formation's are not sent
        self.feed = SetpointFeed(feed_gap_s(scenario.controller.control_rate_hz))
        self.neutral_setpoints = 0
        #: the autopilot's RC_CHANNELS against the setpoints sent (usvlink.companion.readback)
        self.readback = ReadBack()
        self.readback_reports = 0  # RC_CHANNELS taken, judged or not
        self.readback_warnings = 0
        self._readback_wall: float | None = None  # the last RC_CHANNELS arrived
        self._stamps = StampWindow()  # the newest ODOMETRY stamps: rate and hold
        self._hold_said_s = 1.0 / scenario.controller.control_rate_hz  # the hold last logged
        #: what the measured rate means for the tuning (usvlink.control.sampling), and how
        #: often it started to mean something
        self.rate_findings: list[str] = []
        self.rate_warnings = 0
        #: the autopilot's parameters a follower's setpoints depend on, as read, what they do
        #: to them (usvlink.companion.autopilot_params), and how often each was asked for
        self.autopilot_params: dict[str, float] = {}
        self.param_findings: list[str] = []
        self._param_asks: Counter[str] = Counter()
        self._next_rate_judged_s = 0.0
        self._last_telemetry_wall: float | None = None  # any ODOMETRY arrived
        self._taken_wall: float | None = None  # the one last_sample_s was taken from
        self.silent = False
        self._latency_ms: deque[float] = deque(maxlen=LATENCY_WINDOW)
        #: the age of the leader state at every sample that used it, over the whole run
        self.leader_ages = AgeHistogram()
        #: how far ahead of its sample each command acts ([companion] predict_own), and the
        #: delays the states were brought over
        self.actuation = ActuationDelay(
            self.cc.unseen_delay_s, OWN_AHEAD_SAMPLES / scenario.controller.control_rate_hz
        )
        self.own_ahead = AgeHistogram()
        #: [companion] predict_own, outside lockstep (where a command acts at its sample)
        self._predicting = self.cc.predict_own and not lockstep
        self._compute_s = 0.0  # the companion's own time from the delay's estimate to the send
        #: the commands sent last, from when each acts (telemetry clock, estimated): surge
        #: force (N), yaw moment (N m)
        self._acting: deque[tuple[float, float, float]] = deque(maxlen=OWN_ACTING_KEPT)
        self._next_diag_s = 0.0
        self._next_beat = 0.0
        self._next_setup = 0.0
        self._declared: list[Any] = []
        self.inputs: NeighbourInputs | None = None
        # lockstep: the simulator's published time, the samples taken without it, and the
        # heartbeat and set-up timers on the samples' clock
        self._sim_clock: LockstepClock | None = None
        self.lockstep_timeouts = 0
        self._next_beat_t = 0.0
        self._next_setup_t = 0.0

    def clock(self) -> float | None:
        """The receiver's clock for judging arrivals: the latest telemetry time taken, advanced
        by the wall time since it arrived (at most ``leader_max_age_s``: a silent autopilot
        does not let the clock run on; in lockstep not at all). None before any telemetry."""
        last, wall = self.last_sample_s, self._taken_wall
        if last is None or wall is None or self.lockstep:
            return last
        return last + min(max(time.monotonic() - wall, 0.0), self.cc.leader_max_age_s)

    @property
    def link_status(self) -> LinkState:
        return self.policy_state.link

    # ---- resources --------------------------------------------------------------------------
    def open(self) -> None:
        """Declare the publishers, the liveliness token and the subscriptions."""
        vid = self.vessel.id
        self.pub_state = self.session.declare_publisher(
            keys.state(vid), encoding=zenoh.Encoding(STATE_ENCODING)
        )
        self._declared.append(self.pub_state)
        self.pub_diag = self.session.declare_publisher(
            keys.diag(vid), encoding=zenoh.Encoding(DIAG_ENCODING)
        )
        self._declared.append(self.pub_diag)
        self._declared.append(self.session.liveliness().declare_token(keys.alive(vid)))
        if self.lockstep:
            self.pub_done = self.session.declare_publisher(
                keys.lockstep_done(vid), encoding=zenoh.Encoding(TICK_ENCODING)
            )
            self._declared.append(self.pub_done)
            if self.vessel.follower is not None:
                # read after the radio's in-order deliveries up to t: their callbacks have
                # returned by the time the tick that says t is read. A leader hears nothing
                # on the radio: it has nothing to wait for, and the simulator one delivery
                # fewer each sample
                self._sim_clock = LockstepClock(self.session, keys.LOCKSTEP_CLOCK)
        f = self.vessel.follower
        if f is not None:
            self.inputs = NeighbourInputs(
                self.session,
                self.prefix,
                vid,
                f.leader_id,
                self.limits,
                self.clock,
                self.fleet_time,
                in_order=self.lockstep,
            )

    def close(self) -> None:
        """Leave the vessel safe, say its last diagnostics (``final``: the counters of this
        process's whole life), then undeclare everything this companion declared."""
        try:
            self.shutdown()
            self._publish_diag(self.last_sample_s or 0.0, final=True)
            log.info(
                "vessel %d: stopping after %d setpoints; refused: %s; telemetry refused: %s",
                self.vessel.id,
                self.samples,
                self.inputs.rejected() if self.inputs is not None else {},
                dict(self.telemetry_rejected),
            )
        finally:
            if self.inputs is not None:
                self.inputs.close()
                self.inputs = None
            if self._sim_clock is not None:
                self._sim_clock.close()
                self._sim_clock = None
            while self._declared:
                self._declared.pop().undeclare()

    def shutdown(self) -> None:
        """Leave the vessel safe: zero thrust, HOLD, disarmed."""
        for _ in range(3):
            self.link.manual_control(0.0, 0.0)
            self.link.set_mode(RoverMode.HOLD)
            self.link.arm(False)

    # ---- lockstep ---------------------------------------------------------------------------
    def _await_sim_clock(self, clock: LockstepClock, t: float) -> None:
        """Until the simulator has published everything due up to ``t`` (or the wait is
        counted as timed out)."""
        if not clock.wait_until(t, LOCKSTEP_WAIT_S):
            self.lockstep_timeouts += 1
            log.warning("vessel %d: no lockstep clock for t = %.3f s", self.vessel.id, t)

    def _sample_timers(self, t: float) -> None:
        """Lockstep: the heartbeat and the set-up requests on the samples' clock."""
        if t >= self._next_beat_t:
            self._next_beat_t = t + HEARTBEAT_PERIOD_S
            self.link.heartbeat()
        if t >= self._next_setup_t:
            self._next_setup_t = t + SETUP_PERIOD_S
            self._ask(silent=False)

    # ---- MAVLink ----------------------------------------------------------------------------
    def _setup(self, now: float) -> None:
        """Ask for what we need until we have it; arm and set the mode once the run starts."""
        if now < self._next_setup:
            return
        self._next_setup = now + SETUP_PERIOD_S
        last = self._last_telemetry_wall
        silent = last is None or now - last > TELEMETRY_SILENT_S
        if silent and last is not None and not self.silent:
            log.warning(
                "vessel %d: no telemetry for %.1f s: asking again", self.vessel.id, now - last
            )
        self.silent = silent and last is not None
        self._ask(silent)

    def _ask(self, silent: bool) -> None:
        """The set-up requests still needed: the origin, the telemetry rate, arm and mode."""
        if self.origin_offset is None:
            self.link.request_message(MAV.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN)
        if self.fleet_time.offset_us is None:
            self.link.request_message(MAV.MAVLINK_MSG_ID_SYSTEM_TIME)
        want = self._want_rate_hz()
        restream = silent or self._sample_rate_hz() < RATE_SHORTFALL * want
        if restream:
            # the port's default streams are bandwidth on a serial link and wake-ups here:
            # off, and ODOMETRY alone at the control rate, with the UTC offset once a second
            self.link.stop_streams()
            self.link.request_rate(MAV.MAVLINK_MSG_ID_ODOMETRY, want)
            self.link.request_rate(MAV.MAVLINK_MSG_ID_SYSTEM_TIME, SYSTEM_TIME_RATE_HZ)
        heard = self._readback_wall
        if restream or heard is None or time.monotonic() - heard > READBACK_SILENT_S:
            # the channels' readings (the stop above ends RC_CHANNELS' stream group too)
            self.link.request_rate(MAV.MAVLINK_MSG_ID_RC_CHANNELS, READBACK_RATE_HZ)
        asked = CHANNEL_RANGES if self.is_leader else (*AUDITED, *CHANNEL_RANGES)
        for name in asked:
            if name not in self.autopilot_params and self._param_asks[name] < PARAM_ASKS_MAX:
                self._param_asks[name] += 1
                self.link.request_parameter(name)
        fed = self.last_sample_s is not None and self.feed.ready(self.last_sample_s)
        if self.started and not self._engaged() and fed:
            # both at once: the autopilot takes them in order. Only once it has read our
            # setpoints a while: Rover's radio failsafe holds from boot (rcfeed)
            if not self.link.armed:
                self.link.arm(True)
            self.link.set_mode(self._wanted_mode())

    def _not_driving(self) -> bool:
        """The autopilot is not known (from its HEARTBEAT) to be armed in MANUAL, where it
        drives by its channels. Only then do neutral setpoints go: one driven there (by an
        operator, or before this companion's first command) is left alone."""
        return not (self.link.armed and self.link.mode == int(RoverMode.MANUAL))

    def _feed_neutral(self, t: float) -> None:
        """No thrust and no yaw moment: keeps the autopilot's RC input fresh while the
        formation's setpoints are not sent (the leader's always; a follower's until engaged)."""
        self._sent(t, self.link.manual_control(0.0, 0.0))
        self.neutral_setpoints += 1

    def _sent(self, t: float, axes: tuple[int, int]) -> None:
        """A setpoint for the sample at ``t`` went, its (throttle, steering) ``axes`` as sent:
        the feed runs on, and where it lands on the channels is kept to compare with their
        reports (once their ranges are read)."""
        self.feed.sent(t)
        ranges = channel_ranges(self.autopilot_params)
        if ranges is not None:
            low3, high3, low1, high1 = ranges
            self.readback.sent(
                t, (axis_to_pwm(axes[0], low3, high3), axis_to_pwm(axes[1], low1, high1))
            )

    def _on_rc_channels(self, msg: Any) -> None:
        """RC_CHANNELS from the autopilot: what its throttle and steering channels read,
        compared with the setpoints sent lately once the feed has run
        (``rcfeed.ENGAGE_AFTER_S``). A report that cannot be one (fields out of range) is
        counted and dropped. While the companion drives, reports that are none of its
        setpoints (0: the channel read nothing) for ``readback.STALE_S`` are warned of, once
        per run of them."""
        self._readback_wall = time.monotonic()
        boot_ms, throttle, steering = msg.time_boot_ms, msg.chan3_raw, msg.chan1_raw
        if not all(isinstance(x, int) for x in (boot_ms, throttle, steering)) or not (
            0 <= throttle <= UINT16_MAX and 0 <= steering <= UINT16_MAX
        ):
            self.telemetry_rejected["rc_channels"] += 1
            return
        self.readback_reports += 1
        t = boot_ms * 1e-3
        last = self.feed.last_s
        # judged once the feed has run long enough to be read (a report may be stamped a
        # little before the newest setpoint's sample); 0 is a channel that read nothing
        if last is None or not self.feed.ready(max(t, last)) or not self.readback.sent_pairs:
            return  # not fed, or the channels' ranges not read yet
        if self.readback.seen(t, (throttle, steering)) == Report.STALE and self._driving():
            self.readback_warnings += 1
            why = (
                "it drops them (MAV_GCS_SYSID?)"
                if throttle == 0 and steering == 0
                else "another ground station, a joystick or a receiver drives, or the RC1/RC3 "
                "ranges differ from those read"
            )
            log.warning(
                "vessel %d: for %.1f s the autopilot's channels have read throttle %d us and "
                "steering %d us, none of this companion's setpoints: %s",
                self.vessel.id,
                self.readback.unmatched_s(t),
                throttle,
                steering,
                why,
            )

    def _driving(self) -> bool:
        """A follower's autopilot known armed in MANUAL, where it drives by the setpoints."""
        return not self.is_leader and not self._not_driving()

    def _wanted_mode(self) -> RoverMode:
        return RoverMode.AUTO if self.is_leader else RoverMode.MANUAL

    def _engaged(self) -> bool:
        return self.link.armed and self.link.mode == int(self._wanted_mode())

    def _want_rate_hz(self) -> float:
        return self.scenario.controller.control_rate_hz

    def _sample_rate_hz(self) -> float:
        return self._stamps.rate_hz()

    def _judge_rate(self, t: float) -> None:
        """Warn, once per episode, when the autopilot streams slower than the tuning assumes."""
        self._next_rate_judged_s = t + RATE_JUDGED_EVERY_S
        if self.params is None or len(self._stamps) < RATE_JUDGED_FROM:
            return
        found = measured_rate_findings(self.scenario, self.vessel.id, self._sample_rate_hz())
        if found and not self.rate_findings:
            self.rate_warnings += 1
            for finding in found:
                log.warning("vessel %d: %s", self.vessel.id, finding)
        self.rate_findings = found

    def _judge_hold(self) -> None:
        """The authority limit's T, at every sample: how long the stream holds a command
        (``usvlink.control.sampling.StampWindow``), at least the control period."""
        if self.params is None or len(self._stamps) < HOLD_JUDGED_FROM:
            return
        hold = self._stamps.hold_s(1.0 / self.scenario.controller.control_rate_hz)
        if hold == self.params.sample_period_s:
            return
        # said once per quarter of change: a jittery stream may move it every few samples
        said = self._hold_said_s
        level = logging.INFO if abs(hold - said) > HOLD_SAID_CHANGE * said else logging.DEBUG
        if level == logging.INFO:
            self._hold_said_s = hold
        log.log(
            level,
            "vessel %d: the authority limit now assumes commands held %.1f ms (ODOMETRY's "
            "interval; the control period is %.1f ms)",
            self.vessel.id,
            hold * 1e3,
            1e3 / self.scenario.controller.control_rate_hz,
        )
        before = self.params.k_distance
        self.params = follower_params(self.scenario, self.vessel.id, hold)
        follower = self.vessel.follower
        if self.params.k_distance != before and follower is not None:
            log.info(
                "vessel %d: outer gains k1-k3 now %.3f of the scenario's, for %.1f ms holds "
                "(controller.outer_gain_per_sample_max)",
                self.vessel.id,
                self.params.k_distance / follower.gains.k_distance,
                hold * 1e3,
            )

    def _on_parameter(self, msg: Any) -> None:
        """A PARAM_VALUE from the autopilot (an answer, or the broadcast of a parameter a
        ground station set): one of ours is kept when a finite number, and the findings judged
        again; a finding new to this companion is logged once. Others are not ours to judge."""
        name = msg.param_id if isinstance(msg.param_id, str) else ""
        if name not in AUDITED and name not in CHANNEL_RANGES:
            return
        value = msg.param_value
        if not isinstance(value, float) or not math.isfinite(value):
            self.telemetry_rejected["parameter"] += 1
            return
        if self.autopilot_params.get(name) == value:
            return
        self.autopilot_params[name] = value
        found = parameter_findings(self.autopilot_params, self.scenario.mavlink.companion_sysid)
        for finding in found:
            if finding not in self.param_findings:
                log.warning("vessel %d: autopilot parameter %s", self.vessel.id, finding)
        self.param_findings = found

    def _on_system_time(self, msg: Any) -> None:
        """SYSTEM_TIME: the autopilot's UTC offset, once its RTC is set (GPS); a time no
        clock has is counted and dropped."""
        unix_us, boot_ms = msg.time_unix_usec, msg.time_boot_ms
        if not (isinstance(unix_us, int) and isinstance(boot_ms, int)):
            self.telemetry_rejected["system_time"] += 1
            return
        if unix_us == 0:  # the RTC not yet set: asked again at the next set-up
            if not self._rtc_unset_said:
                self._rtc_unset_said = True
                log.warning(
                    "vessel %d: the autopilot has no UTC yet (SYSTEM_TIME 0: no GPS fix?); "
                    "no sample is taken without it",
                    self.vessel.id,
                )
            return
        if not self.fleet_time.observe(unix_us, boot_ms):
            self.telemetry_rejected["system_time"] += 1

    def _on_origin(self, msg: Any) -> None:
        datum = self.scenario.datum
        origin = Datum(from_deg_e7(msg.latitude), from_deg_e7(msg.longitude), msg.altitude / 1e3)
        self.origin_offset = geodetic_to_ned(origin.lat_deg, origin.lon_deg, datum)

    def _resynchronise(self, t: float) -> None:
        """The autopilot's clock restarted (a reboot): start over as on a fresh link."""
        self.clock_restarts += 1
        log.warning(
            "vessel %d: telemetry clock restarted (%.3f s after %.3f s): resynchronising",
            self.vessel.id,
            t,
            self.last_sample_s,
        )
        self.origin_offset = None
        self.fleet_time.clear()
        self.last_sample_s = None
        self.started = False
        self.state = initial_state()
        self.policy_state = PolicyState()
        self.output = None
        if self.params is not None:  # the restarted autopilot's stream is judged afresh
            self.params = follower_params(self.scenario, self.vessel.id)
        self._stamps.clear()
        self.feed.clear()  # the rebooted autopilot has had no RC input
        self.readback.clear()  # nor read any of the setpoints sent before
        self._readback_wall = None  # and streams no RC_CHANNELS until asked again
        self.actuation.clear()
        self._acting.clear()
        # the parameters read again: the autopilot may have been set up anew before it booted
        self.autopilot_params.clear()
        self._param_asks.clear()
        self._hold_said_s = 1.0 / self.scenario.controller.control_rate_hz
        self._next_rate_judged_s = 0.0
        self._next_diag_s = 0.0
        self._next_setup = 0.0
        if self.inputs is not None:
            self.inputs.clear()

    def _on_odometry(self, msg: Any, wall_s: float) -> VesselPose | None:
        """One ODOMETRY sample: judged, published (paced; in lockstep the caller publishes it
        last, as its answer), controlled. The pose taken, or None when refused."""
        if msg.frame_id != MAV.MAV_FRAME_LOCAL_NED:
            self.telemetry_rejected["frame"] += 1
            return None
        if self.silent:
            log.warning("vessel %d: telemetry is back", self.vessel.id)
            self.silent = False
        self._last_telemetry_wall = wall_s
        t = msg.time_usec * 1e-6
        # against the wall time of the last sample taken, not of the last one that arrived:
        # samples refused meanwhile must not make the next good one look like a jump
        taken_wall = self._taken_wall
        elapsed = None if taken_wall is None else wall_s - taken_wall
        verdict = judge_sample(t, self.last_sample_s, elapsed)
        if verdict == Sample.JUMP:
            # one forged or corrupt stamp is dropped; a clock that really jumped keeps going
            self._jump_run += 1
            self.telemetry_rejected[verdict] += 1
            if self._jump_run < JUMP_CONFIRM_SAMPLES:
                return None
            verdict = Sample.RESTART
        self._jump_run = 0
        if verdict == Sample.RESTART:
            self._resynchronise(t)
        elif verdict == Sample.STALE:
            self.telemetry_rejected[verdict] += 1
            return None
        if self.origin_offset is None or self.fleet_time.offset_us is None:
            return None  # not set up: where the fleet frame is, or when UTC is
        north = msg.x + self.origin_offset[0]
        east = msg.y + self.origin_offset[1]
        own = VesselPose(north, east, quaternion_yaw(msg.q), msg.vx, msg.vy, msg.yawspeed)
        judged = judge_own_pose(self.limits, *own)
        if judged != Verdict.OK:
            self.telemetry_rejected[judged] += 1
            return None
        self.last_sample_s = t
        self._taken_wall = wall_s
        self._stamps.add(msg.time_usec)
        if self._predicting:
            self.actuation.add(t, wall_s)
        self._judge_hold()
        if t >= self._next_rate_judged_s:
            self._judge_rate(t)
        if not self.lockstep:
            self._publish_state(own, t)
        if not self.started and t >= self.cc.start_s:
            self.started = True
            self._next_setup = self._next_setup_t = 0.0
            if self.lockstep:
                self._sample_timers(t)
            else:
                self._setup(time.monotonic())
            log.info("vessel %d: run starts at t = %.3f s", self.vessel.id, t)
        if self.started and self.params is not None and self._engaged():
            self._control(own, t)
            self._latency_ms.append((time.monotonic() - wall_s) * 1e3)
        elif self.feed.neutral_due(t) and self._not_driving():
            self._feed_neutral(t)
        if not self.lockstep:
            self._diag_when_due(t)
        return own

    def _diag_when_due(self, t: float) -> None:
        if t >= self._next_diag_s:
            self._next_diag_s = t + 1.0 / self.cc.diag_rate_hz
            self._publish_diag(t)

    def _publish_state(self, own: VesselPose, t: float) -> bool:
        """The vessel's state of its sample at ``t``, stamped in UTC; False, and nothing
        published, without a UTC offset (a sample is taken only once it is known)."""
        stamp = self.fleet_time.to_utc(t)
        if stamp is None:
            return False
        lat, lon = ned_to_geodetic(own.north_m, own.east_m, self.scenario.datum)
        self.seq += 1
        self.pub_state.put(
            encode_state(VesselState(self.vessel.id, self.seq, stamp, *own[:2], lat, lon, *own[2:]))
        )
        return True

    def _control(self, own: VesselPose, t: float) -> None:
        assert self.params is not None and self.inputs is not None
        predicting = self._predicting
        begun = time.monotonic() if predicting else 0.0
        ahead = 0.0
        if predicting and self._taken_wall is not None:
            ahead = self.actuation.delay_s(self._taken_wall, begun + self._compute_s)
        leader = self.inputs.leader.get(t)
        report = self.inputs.obstacles.get(t)
        decision = decide(
            self.policy,
            self.policy_state,
            t,
            None if leader is None else leader.stamp_s,
            None if report is None else report.stamp_s,
        )
        if decision.link == LinkState.LOST and self.policy_state.link != LinkState.LOST:
            assert leader is not None
            log.warning(
                "vessel %d: leader state is %.2f s old: LINK_LOST",
                self.vessel.id,
                t - leader.stamp_s,
            )
        command = decision.command
        if decision.action == Action.CONTROL:
            assert leader is not None
            table = _obstacle_table(report) if decision.use_obstacles else no_obstacles()
            lead = VesselPose(
                leader.north_m,
                leader.east_m,
                leader.psi_rad,
                leader.u_mps,
                leader.v_mps,
                leader.r_radps,
            )
            age = t - leader.stamp_s
            self.leader_ages.add(age)
            if predicting:
                self.own_ahead.add(ahead)
                own = predict_own_over(
                    own,
                    t,
                    ahead,
                    self._acting,
                    self.params.surge_inertia_kg,
                    self.params.yaw_inertia_kgm2,
                    self.params.zeta_m,
                )
            if self.cc.predict_leader:
                lead = predict_pose(lead, age + ahead)
            command = self._step(own, lead, table, t + ahead)
        self.policy_state = after(self.policy_state, decision, t, command)
        self.samples += 1
        if self.sample_log is not None:
            self.sample_log.add(
                t,
                None if leader is None else leader.stamp_s,
                self.params.sample_period_s,
                None if report is None else report.stamp_s,
                len(report.detections) if report is not None and decision.use_obstacles else -1,
                ahead,
            )
        self._sent(t, self.link.manual_control(command[0], command[1], latency_tag(t)))
        if predicting:
            # this sample's own time from the estimate to the send, for the next estimate
            spent = time.monotonic() - begun
            self._compute_s += COMPUTE_GAIN * (spent - self._compute_s)
            # the autopilot applies them in the order they arrive
            acts = t + ahead if not self._acting else max(t + ahead, self._acting[-1][0])
            self._acting.append(
                (
                    acts,
                    command[0] * self.vessel.max_surge_force_n,
                    command[1] * self.vessel.max_yaw_moment_nm,
                )
            )

    def _step(
        self, own: VesselPose, lead: VesselPose, table: npt.NDArray[np.float64], t: float
    ) -> tuple[float, float]:
        """One controller sample; (throttle, steering) in [-1, 1]. Inputs were judged on
        arrival; should the arithmetic still fail, the sample commands zero and is counted."""
        assert self.params is not None
        try:
            state, out = follower_step(self.params, self.state, own, lead, table, t)
            throttle = out.surge_force_n / self.vessel.max_surge_force_n
            steering = out.yaw_moment_nm / self.vessel.max_yaw_moment_nm
            if not (math.isfinite(throttle) and math.isfinite(steering)):
                raise ArithmeticError("non-finite command")
        except (ArithmeticError, ValueError) as exc:
            self.controller_errors += 1
            log.warning(
                "vessel %d: controller sample failed (%s): zero thrust", self.vessel.id, exc
            )
            return (0.0, 0.0)
        self.state, self.output = state, out
        return (max(-1.0, min(1.0, throttle)), max(-1.0, min(1.0, steering)))

    def _publish_diag(self, t: float, final: bool = False) -> None:
        out = self.output
        inputs = self.inputs
        leader = inputs.leader.peek() if inputs is not None else None
        report = inputs.obstacles.peek() if inputs is not None else None
        lat = sorted(list(self._latency_ms)[-LATENCY_REPORTED:])
        diag: dict[str, Any] = {
            "vessel": self.vessel.id,
            "t_s": t,
            "role": str(self.vessel.role),
            "started": self.started,
            "link": str(self.link_status),
            "autopilot": {
                "mode": self.link.mode,
                "armed": self.link.armed,
                "failsafe": self.link.failsafe,
            },
            "telemetry_rate_hz": self._sample_rate_hz(),
            # UTC minus the telemetry clock (us), from SYSTEM_TIME: what the bus's stamps are
            # converted with (None before the autopilot gave one)
            "utc_offset_us": self.fleet_time.offset_us,
            "telemetry_rate_findings": list(self.rate_findings),
            "telemetry_rate_warnings": self.rate_warnings,
            "autopilot_params": dict(self.autopilot_params),
            "autopilot_param_findings": list(self.param_findings),
            # the hold the authority limit assumes (ms; None for a leader)
            "command_hold_ms": None if self.params is None else self.params.sample_period_s * 1e3,
            "leader_age_s": None if leader is None else t - leader.stamp_s,
            "obstacle_age_s": None if report is None else t - report.stamp_s,
            "bad_payloads": inputs.undecodable if inputs is not None else 0,
            "leader_messages": inputs.leader.received if inputs is not None else 0,
            "samples": self.samples,
            # setpoints of no thrust that kept Rover's RC input fresh (usvlink.companion.rcfeed)
            "neutral_setpoints": self.neutral_setpoints,
            # the autopilot's RC_CHANNELS against the setpoints sent (readback)
            "rc_readback": {
                "reports": self.readback_reports,
                "matched": self.readback.matched,
                "foreign": self.readback.foreign,
                "last_foreign_pwm": None
                if self.readback.last_foreign is None
                else list(self.readback.last_foreign),
                "warnings": self.readback_warnings,
            },
            "states_published": self.seq,
            "obstacle_messages": inputs.obstacles.received if inputs is not None else 0,
            "final": final,
            "clock_restarts": self.clock_restarts,
            "rejected": inputs.rejected() if inputs is not None else {},
            "telemetry_rejected": dict(self.telemetry_rejected),
            "controller_errors": self.controller_errors,
            "samples_skipped": self.samples_skipped,
            "lockstep_timeouts": self.lockstep_timeouts,
            # ticks on the simulator's clock key that were not the simulator's (refused)
            "lockstep_bad_ticks": self._sim_clock.bad if self._sim_clock is not None else 0,
            "telemetry_silent": self.silent,
            "leader_age_used_ms": self.leader_ages.summary_ms(),
            "own_ahead_ms": self.own_ahead.summary_ms(),
            "latency_ms_p50": lat[len(lat) // 2] if lat else None,
            "latency_ms_p99": lat[min(len(lat) - 1, int(0.99 * len(lat)))] if lat else None,
            "breaches": list(self.state.breaches),
        }
        if out is not None:
            diag.update(
                {
                    "tau_u_n": out.surge_force_n,
                    "tau_r_nm": out.yaw_moment_nm,
                    "saturated": abs(out.surge_force_n) > self.vessel.max_surge_force_n
                    or abs(out.yaw_moment_nm) > self.vessel.max_yaw_moment_nm,
                    "distance_m": out.distance_m,
                    "obstacle_distance_m": _finite_or_none(out.obstacle_distance_m),
                    "errors": list(out.errors),
                    "z": list(out.z),
                    "bounds": list(out.bounds),
                    "outside": out.outside,
                }
            )
        self.pub_diag.put(encode_diag(diag))

    # ---- the loop ---------------------------------------------------------------------------
    def run(self, should_stop: Callable[[], bool]) -> None:
        """Serve the vessel until ``should_stop()``."""
        with selectors.DefaultSelector() as sel:
            fd = self.link.fileno()
            if fd >= 0:
                sel.register(fd, selectors.EVENT_READ)
            while not should_stop():
                now = time.monotonic()
                last = self._last_telemetry_wall
                # in lockstep the samples drive the timers, unless there are none
                if not self.lockstep or last is None or now - last > TELEMETRY_SILENT_S:
                    if now >= self._next_beat:
                        self._next_beat = now + HEARTBEAT_PERIOD_S
                        self.link.heartbeat()
                    self._setup(now)
                newest = None
                for msg in self.link.poll():
                    kind = msg.get_type()
                    if kind == "ODOMETRY":
                        if newest is not None:
                            self.samples_skipped += 1
                        newest = msg
                    elif kind == "GPS_GLOBAL_ORIGIN":
                        self._on_origin(msg)
                    elif kind == "SYSTEM_TIME":
                        self._on_system_time(msg)
                    elif kind == "PARAM_VALUE":
                        self._on_parameter(msg)
                    elif kind == "RC_CHANNELS":
                        self._on_rc_channels(msg)
                if newest is not None:
                    # a backlog is not replayed: control acts on the freshest sample
                    if self.lockstep:
                        self._lockstep_sample(newest, now)
                    else:
                        self._on_odometry(newest, now)
                if fd >= 0:
                    sel.select(SELECT_TIMEOUT_S)
                else:
                    time.sleep(0.001)

    def _lockstep_sample(self, msg: Any, wall_s: float) -> None:
        """One sample in lockstep: the simulator's clock first, the sample, then the answer."""
        t = msg.time_usec * 1e-6
        if self._sim_clock is not None:
            self._await_sim_clock(self._sim_clock, t)
        own = self._on_odometry(msg, wall_s)
        if self.last_sample_s is not None and self.origin_offset is not None:
            self._sample_timers(t)
        else:
            self._setup(time.monotonic())  # still asking for the origin
        # the answer, after every MAVLink message of the sample: the state it took (the
        # simulator hears a state stamped t as done with t), or a done tick when it took none
        if own is not None and self._publish_state(own, t):
            # the diagnostics after the answer: the simulator steps on meanwhile (it reads
            # them while the companions take the next sample), so they take a core its step
            # leaves idle instead of delaying the answer
            self._diag_when_due(t)
        else:
            self.pub_done.put(encode_tick(LockstepTick(self.vessel.id, t)))


def _obstacle_table(report: ObstacleReport | None) -> npt.NDArray[np.float64]:
    if report is None or not report.detections:
        return no_obstacles()
    return _detections_table(report.detections)


@lru_cache(maxsize=4)
def _detections_table(detections: tuple[Detection, ...]) -> npt.NDArray[np.float64]:
    """(north, east, radius) rows; one report serves the samples until the next (cached)."""
    return np.array([(d.north_m, d.east_m, d.radius_m) for d in detections]).reshape(-1, 3)


def _finite_or_none(x: float) -> float | None:
    return x if math.isfinite(x) else None
