"""One vessel's MAVLink presence: its autopilot, its links, its parser and its tlogs.

An endpoint owns the vessel's own UDP channel (its companion and any ground station) and a link
on the shared fleet GCS stream. Inbound frames go to the autopilot state machine
(``sitl.autopilot.vehicle``); the actions it returns become acks, parameter values, stream
changes and status texts on the right link; telemetry leaves on each link at its own rates
(``RateTable``), with its own sequence numbers, stamped with simulated time.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt
from pymavlink.dialects.v20.ardupilotmega import MAVLink, MAVLink_message

import usvlink
from sitl.autopilot.guided import Pose
from sitl.autopilot.link import UdpChannel
from sitl.autopilot.mission import MissionItem, Send
from sitl.autopilot.params import STREAM_GROUPS, STREAM_PORTS, format_parm, stream_parameter
from sitl.autopilot.streams import DATA_STREAMS, RateTable, autopilot_loop
from sitl.autopilot.telemetry import (
    VehicleSnapshot,
    encode,
    encode_frame,
    micros,
    odometry_frame_at,
)
from sitl.autopilot.tlog import TlogWriter
from sitl.autopilot.vehicle import (
    FTP_ERROR_UNKNOWN_COMMAND,
    FTP_NAK,
    MISSION_MESSAGES,
    Ack,
    Action,
    Autopilot,
    AutopilotConfig,
    FtpNak,
    MissionSend,
    OutputSource,
    ParamValue,
    SendOnce,
    SendVersion,
    SetInterval,
    StatusText,
    StreamRequest,
    stream_effect,
)
from sitl.scenario import World
from usvlink.geodesy import Datum, ned_to_geodetic
from usvlink.mavlink.codec import (
    LATENCY_TAG_MODULUS,
    MAV,
    DatagramParser,
    decode_manual_control,
    deg_e7,
    frame,
    latency_tag,
)
from usvlink.mavlink.signing import advance_signing_clock, sign_outgoing
from usvlink.numeric import AgeHistogram
from usvlink.resources import Closing
from usvlink.rundir import OUTPUT_LOG_COLUMNS, SETPOINT_LOG_COLUMNS, RowLog

log = logging.getLogger(__name__)

#: ODOMETRY send times kept for the loop latency of the setpoints that answer them.
MAX_PENDING_TAGS = 4096
#: Loop-latency samples kept per vessel.
MAX_LATENCY_SAMPLES = 1_000_000
#: The signing timestamps follow the clock at this period (ArduPilot: on GPS time).
SIGNING_SYNC_PERIOD_S = 1.0
#: AUTOPILOT_VERSION flight_sw_version: this package's major, minor, patch and type (0: dev),
#: packed as ArduPilot packs its own.
_MAJOR, _MINOR, _PATCH = (int(part) for part in usvlink.__version__.split(".")[:3])
SIMULATOR_VERSION = (_MAJOR << 24) | (_MINOR << 16) | (_PATCH << 8)
#: STATUSTEXT carries at most 50 characters.
STATUSTEXT_CHARS = 50


@dataclass
class VehicleLink:
    """One vessel on one channel: its own sequence numbers, telemetry rates and tlog (what
    crossed this link, both ways, so ``mavloss.py`` reads the link's own sequence)."""

    channel: UdpChannel
    mav: MAVLink
    rates: RateTable
    gcs: bool
    tlog: TlogWriter | None = None


def _packer(sysid: int) -> MAVLink:
    return MAVLink(None, srcSystem=sysid, srcComponent=MAV.MAV_COMP_ID_AUTOPILOT1)


class AutopilotEndpoint(Closing):
    """The simulated autopilot of one vessel behind its own UDP channel."""

    def __init__(
        self,
        world: World,
        index: int,
        channel: UdpChannel,
        gcs_channel: UdpChannel | None,
        tlog: Path | None,
        signing_key: bytes | None = None,
        gcs_tlog: TlogWriter | None = None,
        monitor_channel: UdpChannel | None = None,
        setpoint_log: Path | None = None,
        output_log: Path | None = None,
    ) -> None:
        """``tlog``: where the vessel's own link is logged; ``setpoint_log``: where each of its
        companion's setpoints is recorded (``usvlink.rundir.setpoint_log_path``);
        ``output_log``: where each change of who sets its actuators is
        (``usvlink.rundir.output_log_path``);
        ``gcs_tlog``: the fleet GCS stream's log, shared by every vessel on it (its owner logs
        what arrives and closes it);
        ``signing_key``: refuse unsigned or badly signed commands, sign all telemetry;
        ``monitor_channel``: a send-only copy of the GCS stream at its rates (the dashboard's),
        a link of its own with its own sequence numbers."""
        vessel = world.fleet.vessels[index]
        ap = world.autopilot
        self.index = index
        self.vessel_id = vessel.id
        self.sysid = vessel.sysid
        self.datum: Datum = world.fleet.datum
        initial = world.vessels[index].initial
        #: how long the autopilot had been up at simulated t = 0 (us): its telemetry clock's lead
        self.booted_us = world.vessels[index].booted_us
        self.home = (initial.x_m, initial.y_m)
        leader = vessel.follower is None
        route = world.sim.leader_waypoints if leader else ()
        self._mission_link: VehicleLink | None = None
        # read at boot, as ArduPilot's AP_Scheduler does
        loop_hz = autopilot_loop(ap.params).rate_hz
        self.own = VehicleLink(
            channel,
            _packer(self.sysid),
            RateTable(ap.rates_hz, loop_rate_hz=loop_hz),
            gcs=False,
            tlog=TlogWriter(tlog) if tlog is not None else None,
        )
        self.links = [self.own]
        #: the vessel on the fleet GCS stream (what arrives there is answered here)
        self.gcs_link: VehicleLink | None = None
        if gcs_channel is not None:
            self.gcs_link = VehicleLink(
                gcs_channel,
                _packer(self.sysid),
                RateTable(ap.gcs_rates_hz, loop_rate_hz=loop_hz),
                gcs=True,
                tlog=gcs_tlog,
            )
            self.links.append(self.gcs_link)
        if monitor_channel is not None:
            self.links.append(
                VehicleLink(
                    monitor_channel,
                    _packer(self.sysid),
                    RateTable(ap.gcs_rates_hz, loop_rate_hz=loop_hz),
                    gcs=True,
                )
            )
        streams = self._stream_rates()
        self.autopilot = Autopilot(
            AutopilotConfig(
                sysid=self.sysid,
                max_surge_force_n=vessel.max_surge_force_n,
                max_yaw_moment_nm=vessel.max_yaw_moment_nm,
                has_path=leader and bool(world.sim.leader_path),
                params=tuple(ap.params.items()),
                home=self._waypoint(*self.home, frame=int(MAV.MAV_FRAME_GLOBAL)),
                route=tuple(
                    self._waypoint(w.north_m, w.east_m, int(MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT))
                    for w in route
                ),
                datum=self.datum,
                streams=tuple(streams.items()),
                rc_input=ap.rc_input,
            )
        )
        # stream rates from the vessel's parameter file (SRn_) apply from the start
        for name, rate_hz in ap.params.items():
            if name in streams:
                for request in stream_effect(name, rate_hz):
                    self._port_stream(request, 0.0)
        self.signing_key = signing_key
        if signing_key is not None:
            for link_id, link in enumerate(self.links):
                sign_outgoing(link.mav, signing_key, link_id)
        self.parser = DatagramParser(signing_key)
        #: UTC of simulated t = 0, in microseconds: every vessel's RTC, set at the run's start
        #: (``sitl.run.FleetSim._start_clock``)
        self.utc_epoch_us = round(time.time() * 1e6)
        self._odom_sent: dict[int, float] = {}
        self.latency_s: list[float] = []
        # simulated time from the ODOMETRY sample to the physics step its setpoint is taken on
        # (on arrival it acts there; read as Rover reads it, from the next read after)
        self.actuation_delay = AgeHistogram()
        #: each of the companion's setpoints since the last flush: the ms of the sample it
        #: answers, the ms it was taken (what ``sitl offline --timing-from`` replays), written
        #: out with the time series to ``setpoint_log`` (``flush_records``; opened at the first)
        self._setpoints = RowLog(setpoint_log, SETPOINT_LOG_COLUMNS)
        #: who set the actuators from which ms (``note_output``), written out the same way
        self._outputs = RowLog(output_log, OUTPUT_LOG_COLUMNS)
        self._output_source = OutputSource.NONE
        mv = world.fleet.mavlink
        self.companion = (mv.companion_sysid, mv.companion_compid)
        #: MANUAL_CONTROL taken from the vessel's own companion (what a setpoint loss is
        #: measured against)
        self.companion_setpoints = 0
        #: when ODOMETRY last went out on the vessel's own link (what lockstep waits on)
        self.last_odometry_s = -1.0
        self._next_signing_sync_s = 0.0

    # ---- inbound ----------------------------------------------------------------------------
    def receive(self, t_s: float, truth: npt.NDArray[np.float64], load_permille: int) -> None:
        """Read what waits on the vessel's own channel."""
        channel = self.own.channel
        for addr, data in channel.receive():
            # the companion's setpoints at the control rate skip the parser, unless they must
            # be signed (the fast decoder takes unsigned frames only)
            mc = decode_manual_control(data) if self.signing_key is None else None
            if mc is not None:
                channel.trust(addr)
                channel.tally(addr).taken += 1
                self.parser.stats.messages += 1
                if (mc.src_system, mc.src_component) == self.companion:
                    self._companion_setpoint(mc.tag, t_s)
                self._log(self.own, data)
                self.act(self.own, self.autopilot.handle_manual_control(mc, t_s), truth, t_s)
                continue
            taken = False
            for msg in self.parser.parse(data):
                channel.trust(addr)
                taken = True
                source = (msg.get_srcSystem(), msg.get_srcComponent())
                if (
                    msg.get_msgId() == MAV.MAVLINK_MSG_ID_MANUAL_CONTROL
                    and source == self.companion
                ):
                    self._companion_setpoint(msg.aux1, t_s)
                self.handle(msg, self.own, t_s, truth, load_permille)
            if taken:
                channel.tally(addr).taken += 1

    def _companion_setpoint(self, tag: int, t_s: float) -> None:
        """A setpoint of the vessel's own companion arrived at simulated ``t_s``: count it, and
        time the loop from the ODOMETRY it answers (wall time, and simulated time to the physics
        step it is taken on: what ``[sim.offline] actuation_delay_s`` models; Rover's read of
        its RC input comes after, ``sitl.autopilot.rcin``)."""
        self.companion_setpoints += 1
        if 0 <= tag < LATENCY_TAG_MODULUS:
            acted_ms = round(t_s * 1000.0)
            # the tag is the sample's ms on the autopilot's clock, booted_us ahead
            delay_ms = (acted_ms + self.booted_us // 1000 - tag) % LATENCY_TAG_MODULUS
            self.actuation_delay.add(delay_ms / 1000.0)
            self._setpoints.add(acted_ms - delay_ms, acted_ms)
        sent = self._odom_sent.get(tag)
        if sent is not None and len(self.latency_s) < MAX_LATENCY_SAMPLES:
            self.latency_s.append(time.monotonic() - sent)

    def note_output(self, t_s: float) -> None:
        """The actuators act from ``t_s`` on: who sets them is recorded when that changes
        (what ``sitl offline --timing-from`` needs where the companion did not)."""
        source = self.autopilot.output_source(self.companion)
        if source != self._output_source:
            self._output_source = source
            self._outputs.add(round(t_s * 1000.0), int(source))

    def handle_datagram(
        self, data: bytes, link: VehicleLink, t_s: float, truth: npt.NDArray[np.float64], load: int
    ) -> int:
        """Parse (and verify) a datagram that arrived on ``link``; messages taken."""
        taken = 0
        for msg in self.parser.parse(data):
            taken += 1
            self.handle(msg, link, t_s, truth, load)
        return taken

    def handle(
        self,
        msg: MAVLink_message,
        link: VehicleLink,
        t_s: float,
        truth: npt.NDArray[np.float64],
        load_permille: int,
    ) -> None:
        """One decoded message that arrived on ``link``."""
        if not link.gcs:  # the GCS stream's owner logs what arrives on it, once
            self._log(link, bytes(msg.get_msgbuf()))
        if msg.get_type() in MISSION_MESSAGES:
            self._mission_link = link  # where the transfer's retries and replies go
        self.autopilot.pose = self.pose(truth)
        self.act(link, self.autopilot.handle(msg, t_s), truth, t_s, load_permille)

    def pose(self, truth: npt.NDArray[np.float64]) -> Pose:
        """The vessel's position and heading, as its AHRS would estimate them."""
        row = truth[self.index]
        return Pose(float(row[0]), float(row[1]), float(row[2]))

    def nav_velocity(self, t_s: float, truth: npt.NDArray[np.float64]) -> tuple[float, float]:
        """(surge speed, yaw rate) of a vessel its autopilot navigates: GUIDED, RTL, LOITER,
        or AUTO on a route."""
        ap = self.autopilot
        ap.pose = self.pose(truth)
        speed, rate, actions = ap.navigate(t_s)
        self.act(self.own, actions, truth, t_s)
        return speed, rate

    def update(self, t_s: float, truth: npt.NDArray[np.float64]) -> None:
        """Advance the autopilot's timers (the setpoint failsafe, the signing clock)."""
        self.autopilot.pose = self.pose(truth)
        self.act(None, self.autopilot.update(t_s), truth, t_s)
        if self.signing_key is not None and t_s >= self._next_signing_sync_s:
            self._next_signing_sync_s = t_s + SIGNING_SYNC_PERIOD_S
            for link in self.links:
                advance_signing_clock(link.mav)

    def act(
        self,
        link: VehicleLink | None,
        actions: list[Action],
        truth: npt.NDArray[np.float64],
        t_s: float,
        load_permille: int = 0,
    ) -> None:
        """Carry out what the autopilot decided, replying on ``link``."""
        for action in actions:
            if isinstance(action, StatusText):
                text = action.text.encode()[:STATUSTEXT_CHARS]
                for each in self.links:
                    self._send(each, each.mav.statustext_encode(action.severity, text))
                log.info("vessel %d: %s", self.vessel_id, action.text)
            elif isinstance(action, StreamRequest) and action.link is not None:
                self._port_stream(action, t_s)
            elif isinstance(action, MissionSend) and link is None:
                # the upload's own retries, from the timers: on the transfer's link
                if self._mission_link is not None or action.everyone:
                    self.act(self._mission_link or self.own, [action], truth, t_s)
            elif link is None:
                continue
            elif isinstance(action, Ack):
                self._send(
                    link,
                    link.mav.command_ack_encode(
                        action.command,
                        action.result,
                        0,
                        0,
                        action.target_system,
                        action.target_component,
                    ),
                )
            elif isinstance(action, SendOnce):
                snap = self.snapshot(t_s, truth, load_permille)
                self._send(
                    link, encode(action.message_name, link.mav, snap, self.datum, self.utc_epoch_us)
                )
            elif isinstance(action, ParamValue):
                kind = MAV.MAV_PARAM_TYPE_INT32 if action.integer else MAV.MAV_PARAM_TYPE_REAL32
                self._send(
                    link,
                    link.mav.param_value_encode(
                        action.name.encode(), action.value, kind, action.count, action.index
                    ),
                )
            elif isinstance(action, SendVersion):
                self._send(link, self._autopilot_version(link, action.capabilities))
            elif isinstance(action, MissionSend):
                if action.everyone:
                    for each in self.links:
                        self._send(each, self._mission_message(each, action.send))
                elif link is not None:
                    self._send(link, self._mission_message(link, action.send))
            elif isinstance(action, FtpNak):
                payload = bytearray(251)
                payload[0:2] = action.seq.to_bytes(2, "little")
                payload[2] = action.session
                payload[3] = FTP_NAK
                payload[4] = 1  # size: one byte of data, the error code
                payload[5] = action.req_opcode
                payload[12] = FTP_ERROR_UNKNOWN_COMMAND
                self._send(
                    link,
                    link.mav.file_transfer_protocol_encode(
                        0, action.target_system, action.target_component, payload
                    ),
                )
            elif isinstance(action, SetInterval):
                link.rates.set_interval(action.message_name, action.interval_s, t_s)
            elif isinstance(action, StreamRequest):
                link.rates.request_stream(action.stream_id, action.rate_hz, action.start, t_s)

    def _port_stream(self, request: StreamRequest, t_s: float) -> None:
        """An SRn_ parameter's request: the group's rate on the link of that serial port."""
        target = self.own if request.link == "own" else self.gcs_link
        if target is not None:
            target.rates.request_stream(request.stream_id, request.rate_hz, request.start, t_s)

    def _stream_rates(self) -> dict[str, float]:
        """The SRn_ parameters as the links' rate tables have them: each group at the highest
        rate of its messages (0: off)."""
        out: dict[str, float] = {}
        for port, kind in STREAM_PORTS.items():
            link = self.own if kind == "own" else self.gcs_link
            for group, stream_id in STREAM_GROUPS.items():
                rates = [link.rates.rate_hz(n) for n in DATA_STREAMS[stream_id]] if link else [0.0]
                out[stream_parameter(port, group)] = max(rates)
        return out

    def _autopilot_version(self, link: VehicleLink, capabilities: int) -> MAVLink_message:
        """AUTOPILOT_VERSION: honest capability bits; the version of this simulator."""
        zeros8 = [0] * 8
        return link.mav.autopilot_version_encode(
            capabilities,
            SIMULATOR_VERSION,
            0,
            0,
            0,
            zeros8,
            zeros8,
            zeros8,
            0,
            0,
            self.sysid,
            [0] * 18,
        )

    def _waypoint(self, north_m: float, east_m: float, frame: int) -> MissionItem:
        """A NAV_WAYPOINT in the frame Rover gives its items in MISSION_ITEM_INT too
        (``AP_Mission::mission_cmd_to_mavlink_int``: GLOBAL for home, GLOBAL_RELATIVE_ALT for
        the route; never the ``_INT`` frames)."""
        lat, lon = ned_to_geodetic(north_m, east_m, self.datum)
        return MissionItem(int(MAV.MAV_CMD_NAV_WAYPOINT), frame, deg_e7(lat), deg_e7(lon))

    def _mission_message(self, link: VehicleLink, send: Send) -> MAVLink_message:
        mav = link.mav
        peer_sys, peer_comp = send.peer
        if send.kind == "count":
            return mav.mission_count_encode(peer_sys, peer_comp, send.value, 0)
        if send.kind == "request":
            return mav.mission_request_int_encode(peer_sys, peer_comp, send.seq, 0)
        if send.kind == "ack":
            return mav.mission_ack_encode(peer_sys, peer_comp, send.value, 0)
        if send.kind == "current":
            return mav.mission_current_encode(send.seq, send.value)
        if send.kind == "reached":
            return mav.mission_item_reached_encode(send.seq)
        it = send.item
        assert it is not None
        current = int(send.seq == self.autopilot.mission.current)
        if send.kind == "item_legacy":
            return mav.mission_item_encode(
                peer_sys, peer_comp, send.seq, it.frame, it.command, current, it.autocontinue,
                *it.params, it.lat_e7 * 1e-7, it.lon_e7 * 1e-7, it.alt_m, 0,
            )  # fmt: skip
        return mav.mission_item_int_encode(
            peer_sys, peer_comp, send.seq, it.frame, it.command, current, it.autocontinue,
            *it.params, it.lat_e7, it.lon_e7, it.alt_m, 0,
        )  # fmt: skip

    def save_parameters(self, path: Path) -> None:
        """The vessel's parameters as they are now, as a MAVProxy ``.parm`` file."""
        path.write_text(format_parm(self.autopilot.parameters()), encoding="utf-8")

    # ---- outbound ---------------------------------------------------------------------------
    def next_due_s(self) -> float:
        ap = self.autopilot
        return min(
            ap.read_radio_due_s(),
            ap.motors_due_s(),
            ap.failsafe_due_s(),
            *(link.rates.next_due_s() for link in self.links),
        )

    def emit(
        self,
        t_s: float,
        truth: npt.NDArray[np.float64],
        load_permille: int,
        gcs: bool,
        snap: VehicleSnapshot | None = None,
    ) -> VehicleSnapshot | None:
        """Every telemetry message due at ``t_s`` on the fleet GCS stream's links (``gcs``) or
        on the vessel's own port's; ``snap``: the snapshot of this instant, if one was taken.
        The snapshot used, if one was needed. Unsigned ODOMETRY, most of what goes out, needs
        none: it is framed from the truth alone (a snapshot reads the autopilot's status)."""
        usec = micros(t_s) + self.booted_us  # the autopilot's clock
        for link in self.links:
            if link.gcs != gcs:
                continue
            names = link.rates.due(t_s)
            if not names:
                continue
            for name in names:
                if name == "ODOMETRY" and not link.mav.signing.sign_outgoing:
                    row = truth[self.index]
                    data = odometry_frame_at(
                        link.mav, usec, row[0], row[1], row[2], row[3], row[4], row[5]
                    )
                else:
                    if snap is None:
                        snap = self.snapshot(t_s, truth, load_permille)
                    data = encode_frame(name, link.mav, snap, self.datum, self.utc_epoch_us)
                self._send_frame(link, data)
                if name == "ODOMETRY" and not link.gcs:
                    self.last_odometry_s = t_s
                    sent = self._odom_sent
                    sent[latency_tag(usec * 1e-6)] = time.monotonic()
                    if len(sent) > MAX_PENDING_TAGS:
                        del sent[next(iter(sent))]
        return snap

    def snapshot(
        self, t_s: float, truth: npt.NDArray[np.float64], load_permille: int
    ) -> VehicleSnapshot:
        row = truth[self.index]
        ap = self.autopilot
        errors = self.parser.stats.bad_frames + self.parser.stats.unknown_ids
        return VehicleSnapshot(
            t_s,
            row[0],
            row[1],
            row[2],
            row[3],
            row[4],
            row[5],
            self.home[0],
            self.home[1],
            ap.throttle if ap.actuator_commands() != (0.0, 0.0) else 0.0,
            ap.base_mode(),
            int(ap.mode),
            ap.system_status(),
            errors,
            load_permille,
            ap.mission.current,
            ap.mission.count,
            self._mission_state(),
            self.booted_us,
            ap.rc_pwms(),
        )

    def _mission_state(self) -> int:
        """MISSION_CURRENT's mission_state."""
        ap = self.autopilot
        if not ap.mission.has_route():
            return int(MAV.MISSION_STATE_NO_MISSION)
        if ap.mission.current >= ap.mission.count:
            return int(MAV.MISSION_STATE_COMPLETE)
        if ap.follows_route:
            return int(MAV.MISSION_STATE_ACTIVE)
        return int(MAV.MISSION_STATE_NOT_STARTED)

    def _send(self, link: VehicleLink, msg: MAVLink_message) -> None:
        self._send_frame(link, frame(link.mav, msg))

    def _send_frame(self, link: VehicleLink, data: bytes) -> None:
        link.channel.send(data)
        self._log(link, data)

    @staticmethod
    def _log(link: VehicleLink, data: bytes) -> None:
        if link.tlog is not None:
            link.tlog.add(data)

    def flush(self) -> None:
        """The tlogs' frames since the last flush to their files: one write each."""
        for link in self.links:
            if link.tlog is not None:
                link.tlog.flush()

    def flush_records(self) -> None:
        """The setpoint and output rows since the last call to their files (a block each,
        when there are rows: the simulator calls this with its time series', about once a
        simulated second, where the tlogs go each step)."""
        self._setpoints.flush()
        self._outputs.flush()

    # ---- reporting --------------------------------------------------------------------------
    def latency_stats(self) -> dict[str, float] | None:
        if not self.latency_s:
            return None
        ms = np.array(self.latency_s) * 1e3
        return {
            "p50_ms": float(np.percentile(ms, 50)),
            "p99_ms": float(np.percentile(ms, 99)),
            "max_ms": float(ms.max()),
            "samples": len(ms),
        }

    def actuation_delay_stats(self) -> dict[str, object] | None:
        """The simulated delay from sample to action: p50, p99, max (ms), and the count per ms."""
        summary = self.actuation_delay.summary_ms()
        if summary is None:
            return None
        return {**summary, "count_by_ms": self.actuation_delay.count_by_ms()}

    def stats(self, shift_s: float = 0.0) -> dict[str, object]:
        """For summary.json; simulated times less ``shift_s``."""
        ap = self.autopilot

        def at(t: float | None) -> float | None:
            return None if t is None else t - shift_s

        return {
            "sysid": self.sysid,
            "final_mode": ap.mode.name,
            "armed": ap.armed,
            "counters": dict(ap.counters),
            "bad_frames": self.parser.stats.bad_frames,
            "unknown_ids": self.parser.stats.unknown_ids,
            "companion_setpoints": self.companion_setpoints,
            # when the scripted path started (AUTO, armed), simulated s; None: not on it
            "path_start_s": ap.mission_start_s if ap.follows_path else None,
            # the radio failsafe's conditions (FS_THR_ENABLE): the last setpoint read before
            # each, and when MANUAL stopped taking the channels until new ones came
            "radio_failsafe": [
                {"last_input_s": at(r.last_input_s), "from_s": at(r.from_s), "to_s": at(r.to_s)}
                for r in ap.radio_losses
            ],
            "signing": None
            if self.signing_key is None
            else {
                "good": self.parser.signing.goodsig_count,
                "bad": self.parser.signing.badsig_count,
                "unsigned_refused": self.parser.signing.reject_count,
                "unsigned_accepted": self.parser.signing.unsigned_count,
                "replays": self.parser.stats.replays,
            },
        }

    def traffic(self) -> dict[str, object]:
        """What crossed the vessel's own link: it includes whatever a companion sent on its
        own timers (heartbeats, repeated requests), so it depends on the wall clock."""
        return {
            "messages_in": self.parser.stats.messages,
            "tlog_records": self.own.tlog.records if self.own.tlog is not None else 0,
            "datagrams_by_host": {
                host: tally.as_dict() for host, tally in self.own.channel.hosts.items()
            },
            "kernel_drops": self.own.channel.kernel_drops(),
        }

    def close(self) -> None:
        """Close the own link's tlog, the setpoint and output records and the channel (the
        GCS stream's are shared)."""
        try:
            if self.own.tlog is not None:
                self.own.tlog.close()
            self._setpoints.close()
            self._outputs.close()
        finally:
            self.own.channel.close()
