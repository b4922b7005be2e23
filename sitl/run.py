"""``sitl run``: the fleet in real time (or sped up), each vessel behind its own MAVLink endpoint.

One process: the truth model of every vessel (RK4 at the physics rate), one simulated autopilot
per vessel (``sitl.autopilot.vehicle``), one UDP endpoint per vessel for its companion and any
ground station, and one fleet GCS stream. Simulated time follows the wall clock times the speed-up;
telemetry is scheduled on simulated time and stamped with it.
"""

from __future__ import annotations

import logging
import math
import selectors
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType

import numpy as np
import numpy.typing as npt
from pymavlink.dialects.v20.ardupilotmega import MAVLink, MAVLink_message

from sitl.autopilot.link import UdpChannel
from sitl.autopilot.streams import RateTable
from sitl.autopilot.telemetry import VehicleSnapshot, encode, encode_frame
from sitl.autopilot.tlog import TlogWriter
from sitl.autopilot.vehicle import (
    Ack,
    Action,
    Autopilot,
    AutopilotConfig,
    ParamValue,
    SendOnce,
    SetInterval,
    StatusText,
    StreamRequest,
)
from sitl.bus import DIAG_COLUMNS, SimBus
from sitl.dynamics.fleet import advance_compiled
from sitl.dynamics.vessel import KIND_HULL, KIND_SCHEDULE
from sitl.offline import BASE_COLUMNS, PAIR_COLUMNS, build_fleet_model
from sitl.summary import control_points, obstacle_distances, summarise
from usvlink.mavlink.codec import (
    MAV,
    DatagramParser,
    decode_manual_control,
    frame,
    latency_tag,
)
from usvlink.rundir import (
    SeriesWriter,
    timeseries_path,
    tlog_path,
    write_scenario,
    write_summary,
    write_timeseries,
)
from usvlink.scenario import ROLE_LEADER, Endpoint, Scenario, VesselConfig

log = logging.getLogger(__name__)

SERIES_COLUMNS = [*BASE_COLUMNS, "mode", "armed", "failsafe"]
FOLLOWER_SERIES_COLUMNS = PAIR_COLUMNS
MAX_LAG_S = 0.25  # simulated time the loop may fall behind before it stops catching up


@dataclass
class VehicleLink:
    """One vessel on one channel: its own sequence numbers and telemetry rates."""

    channel: UdpChannel
    mav: MAVLink
    rates: RateTable
    gcs: bool


class SimVessel:
    def __init__(self, scenario: Scenario, config: VesselConfig, index: int) -> None:
        self.config = config
        self.index = index
        self.sysid = config.sysid
        mv = scenario.mavlink
        self.autopilot = Autopilot(
            AutopilotConfig(
                sysid=self.sysid,
                max_surge_force_n=config.max_surge_force_n,
                max_yaw_moment_nm=config.max_yaw_moment_nm,
                setpoint_timeout_s=mv.setpoint_timeout_s,
                allowed_sources=(*mv.allowed_sources, (self.sysid, mv.companion_compid)),
                has_mission=config.role == ROLE_LEADER and bool(scenario.leader_path),
            )
        )
        self.links: list[VehicleLink] = []
        self.parser = DatagramParser()  # for its own endpoint
        self.tlog: TlogWriter | None = None
        self.home = (config.initial.x_m, config.initial.y_m)


class FleetSim:
    """The real-time fleet. Use as a context manager; ``run`` until done or told to stop."""

    def __init__(
        self,
        scenario: Scenario,
        out_dir: Path | None,
        speedup: float = 1.0,
        bus: bool = True,
        summary_from_s: float = 0.0,
    ) -> None:
        """``bus``: host the Zenoh router, radio and sensors (when the scenario has endpoints).
        ``summary_from_s``: the summary covers simulated time from here (the formation's start),
        with times shifted so that it reads 0."""
        if speedup <= 0.0:
            raise ValueError("speedup must be > 0")
        self.want_bus = bus and bool(scenario.zenoh.router_listen)
        self.bus: SimBus | None = None
        self.summary_from_s = summary_from_s
        self._odom_sent: list[dict[int, float]] = [{} for _ in scenario.vessels]
        self.latency_s: list[list[float]] = [[] for _ in scenario.vessels]
        self.scenario = scenario
        self.out_dir = out_dir
        self.speedup = speedup
        self.dt = 1.0 / scenario.simulation.physics_rate_hz
        self.log_dt = 1.0 / scenario.simulation.log_rate_hz
        self.model = build_fleet_model(scenario)
        # every vessel starts as a hull at its configured state; the leader follows its path
        # (kinematically) only while armed in AUTO
        self.model.kinds[:] = KIND_HULL
        self.x = np.array(
            [
                (p.x_m, p.y_m, p.psi_rad, p.u_mps, p.v_mps, p.r_radps)
                for p in (v.initial for v in scenario.vessels)
            ]
        )
        self.steps = 0
        self.next_log_s = 0.0
        self.vessels = [SimVessel(scenario, v, i) for i, v in enumerate(scenario.vessels)]
        self.by_sysid = {v.sysid: v for v in self.vessels}
        self.channels: list[UdpChannel] = []
        self.gcs_channel: UdpChannel | None = None
        self.gcs_parser = DatagramParser()
        self.unix_start_s = time.time()
        self._selector = selectors.DefaultSelector()
        self._records: list[tuple[float, npt.NDArray[np.float64], npt.NDArray[np.float64]]] = []
        self._unflushed = 0
        self._all_t: list[float] = []
        self._all_truth: list[npt.NDArray[np.float64]] = []
        self._writers: list[SeriesWriter] = []
        self._busy_s = 0.0
        self._wall_s = 1e-9
        self.lag_events = 0
        self._next_event = 0.0
        self.dropped_no_target = 0
        self.closed = False
        # compile (or load from the cache) before any socket or clock starts
        advance_compiled(0.0, self.x.copy(), self.dt, 1, self.model)

    @property
    def t_s(self) -> float:
        return self.steps * self.dt

    # ---- set-up and tear-down -------------------------------------------------------------
    def __enter__(self) -> FleetSim:
        try:
            self._open()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def _open(self) -> None:
        mv = self.scenario.mavlink
        if self.out_dir is not None:
            self.out_dir.mkdir(parents=True, exist_ok=True)
            write_scenario(self.out_dir, self.scenario)
        for v in self.vessels:
            port = self.scenario.mavlink_port(v.config.id)
            channel = UdpChannel(f"vessel {v.config.id}", Endpoint(mv.bind_host, port))
            self.channels.append(channel)
            self._selector.register(channel.sock, selectors.EVENT_READ, len(self.channels) - 1)
            v.links.append(
                VehicleLink(channel, _packer(v.sysid), RateTable(dict(mv.rates_hz)), gcs=False)
            )
        if mv.gcs_output is not None:
            self.gcs_channel = UdpChannel(
                "fleet GCS", Endpoint(mv.bind_host, 0), destination=mv.gcs_output
            )
            self.channels.append(self.gcs_channel)
            self._selector.register(
                self.gcs_channel.sock, selectors.EVENT_READ, len(self.channels) - 1
            )
            for v in self.vessels:
                v.links.append(
                    VehicleLink(
                        self.gcs_channel, _packer(v.sysid), RateTable(dict(mv.gcs_rates_hz)), True
                    )
                )
        if self.want_bus:
            self.bus = SimBus(self.scenario)
        if self.out_dir is not None:
            for v in self.vessels:
                v.tlog = TlogWriter(tlog_path(self.out_dir, v.config.id))
                cols = list(SERIES_COLUMNS)
                if v.config.follower is not None:
                    cols += FOLLOWER_SERIES_COLUMNS
                self._writers.append(SeriesWriter(timeseries_path(self.out_dir, v.config.id), cols))

    def endpoints(self) -> list[str]:
        lines = []
        for v, ch in zip(self.vessels, self.channels, strict=False):
            host, port = ch.address
            lines.append(f"vessel {v.config.id} (sysid {v.sysid}): udp {host}:{port}")
        mv = self.scenario.mavlink
        if mv.gcs_output is not None:
            lines.append(f"fleet GCS stream -> {mv.gcs_output} (mavproxy.py --master=udpin:...)")
        return lines

    def close(self) -> dict[str, object] | None:
        """Close sockets, flush logs, write the time series and summary. Idempotent."""
        if self.closed:
            return None
        self.closed = True
        summary = None
        try:
            self._flush_records()
            for v in self.vessels:
                if v.tlog is not None:
                    v.tlog.close()
            for w in self._writers:
                w.close()
            if self.out_dir is not None and self._all_t:
                summary = self._write_summary()
        finally:
            for ch in self.channels:
                ch.close()
            self._selector.close()
            if self.bus is not None:
                self.bus.close()
        return summary

    # ---- the loop -------------------------------------------------------------------------
    def run(
        self,
        duration_s: float | None,
        should_stop: Callable[[], bool],
        progress: Callable[[float, float], None] | None = None,
    ) -> None:
        """Run until ``duration_s`` of simulated time has passed or ``should_stop()``;
        ``progress(t_s, duration_s)`` about four times a second."""
        next_progress = 0.0
        wall0 = time.monotonic()
        self.unix_start_s = time.time() - self.t_s  # SYSTEM_TIME: the epoch of simulated t = 0
        self._emit_and_record()
        ready: list[int] = []
        while not should_stop():
            if duration_s is not None and self.t_s >= duration_s - 1e-9:
                break
            busy0 = time.monotonic()
            self._receive(ready)
            self._update_autopilots()
            target = (time.monotonic() - wall0) * self.speedup
            if duration_s is not None:
                target = min(target, duration_s)
            if target - self.t_s > MAX_LAG_S:
                self.lag_events += 1
                log.warning("simulation fell %.2f s behind the wall clock", target - self.t_s)
                wall0 += (target - self.t_s - MAX_LAG_S) / self.speedup
                target = self.t_s + MAX_LAG_S
            self._advance_to(target)
            if self.bus is not None:
                self.bus.tick(self.t_s, self.x)
            for v in self.vessels:
                if v.tlog is not None:
                    v.tlog.flush()
            if self._unflushed * self.log_dt >= 1.0:
                self._flush_records()
            if progress is not None and time.monotonic() >= next_progress:
                next_progress = time.monotonic() + 0.25
                progress(self.t_s, duration_s if duration_s is not None else math.inf)
            now = time.monotonic()
            self._busy_s += now - busy0
            wake = wall0 + (self.t_s + self.dt) / self.speedup
            events = self._selector.select(max(wake - now, 0.0))
            ready = [key.data for key, _ in events]
            self._wall_s = max(time.monotonic() - wall0, 1e-9)

    def _next_event_s(self) -> float:
        next_event = self.next_log_s
        for v in self.vessels:
            for link in v.links:
                due = link.rates.next_due_s()
                if due < next_event:
                    next_event = due
        return next_event

    def _advance_to(self, target_s: float) -> None:
        while self.t_s + 0.5 * self.dt <= target_s:
            next_event = self._next_event
            to_target = int((target_s - self.t_s) / self.dt + 1e-9)
            to_event = math.ceil((next_event - self.t_s) / self.dt - 1e-9)
            steps = max(1, min(to_target, to_event))
            self._apply_commands()
            self.x = advance_compiled(self.t_s, self.x, self.dt, steps, self.model)
            self.steps += steps
            self._emit_and_record()

    def _apply_commands(self) -> None:
        for v in self.vessels:
            ap = v.autopilot
            tau_u, tau_r = ap.actuator_commands()
            self.model.commands[v.index, 0] = tau_u
            self.model.commands[v.index, 1] = tau_r
            if ap.follows_mission:
                if self.model.kinds[v.index] != KIND_SCHEDULE:
                    self.model.schedule_start_s[v.index] = ap.mission_start_s
                self.model.kinds[v.index] = KIND_SCHEDULE
            else:
                self.model.kinds[v.index] = KIND_HULL

    def _update_autopilots(self) -> None:
        t = self.t_s
        for v in self.vessels:
            self._act(v, None, v.autopilot.update(t))

    # ---- inbound --------------------------------------------------------------------------
    def _receive(self, ready: list[int]) -> None:
        """Read the channels the last select() found readable."""
        t = self.t_s
        n = len(self.vessels)
        for k in ready:
            channel = self.channels[k]
            if k < n:
                v = self.vessels[k]
                link = v.links[0]
                for _addr, data in channel.receive():
                    mc = decode_manual_control(data)
                    if mc is not None:  # the companion's 200 Hz setpoints: skip the parser
                        v.parser.stats.messages += 1
                        sent = self._odom_sent[k].get(mc.tag)
                        if sent is not None and len(self.latency_s[k]) < 1_000_000:
                            self.latency_s[k].append(time.monotonic() - sent)
                        if v.tlog is not None:
                            v.tlog.add(data)
                        self._act(v, link, v.autopilot.handle_manual_control(mc, t))
                        continue
                    for msg in v.parser.parse(data):
                        self._log_in(v, msg)
                        self._act(v, link, v.autopilot.handle(msg, t))
            else:
                for _addr, data in channel.receive():
                    for msg in self.gcs_parser.parse(data):
                        self._route_gcs(msg, t)
        if ready:
            self._next_event = self._next_event_s()

    def _route_gcs(self, msg: MAVLink_message, t: float) -> None:
        target = getattr(msg, "target_system", getattr(msg, "target", None))
        if msg.get_type() == "HEARTBEAT":
            return
        if target == 0 and msg.get_type() == "REQUEST_DATA_STREAM":
            recipients = self.vessels
        elif target in self.by_sysid:
            recipients = [self.by_sysid[target]]
        else:
            self.dropped_no_target += 1
            return
        for v in recipients:
            self._log_in(v, msg)
            self._act(v, v.links[-1], v.autopilot.handle(msg, t))

    @staticmethod
    def _log_in(v: SimVessel, msg: MAVLink_message) -> None:
        if v.tlog is not None:
            v.tlog.add(bytes(msg.get_msgbuf()))

    def _act(self, v: SimVessel, link: VehicleLink | None, actions: list[Action]) -> None:
        t = self.t_s
        for action in actions:
            if isinstance(action, StatusText):
                for each in v.links:
                    self._send(
                        v,
                        each,
                        each.mav.statustext_encode(action.severity, action.text.encode()[:50]),
                    )
                log.info("vessel %d: %s", v.config.id, action.text)
                continue
            if link is None:
                continue
            if isinstance(action, Ack):
                self._send(
                    v,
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
                self._send(
                    v,
                    link,
                    encode(
                        action.message_name,
                        link.mav,
                        self._snapshot(v),
                        self.scenario.datum,
                        self.unix_start_s,
                    ),
                )
            elif isinstance(action, ParamValue):
                self._send(
                    v,
                    link,
                    link.mav.param_value_encode(
                        action.name.encode(),
                        action.value,
                        MAV.MAV_PARAM_TYPE_REAL32,
                        action.count,
                        action.index,
                    ),
                )
            elif isinstance(action, SetInterval):
                link.rates.set_interval(action.message_name, action.interval_s, t)
            elif isinstance(action, StreamRequest):
                link.rates.request_stream(action.stream_id, action.rate_hz, action.start, t)

    # ---- outbound -------------------------------------------------------------------------
    def _send(self, v: SimVessel, link: VehicleLink, msg: MAVLink_message) -> None:
        self._send_frame(v, link, frame(link.mav, msg))

    @staticmethod
    def _send_frame(v: SimVessel, link: VehicleLink, data: bytes) -> None:
        link.channel.send(data)
        if v.tlog is not None:
            v.tlog.add(data)

    def _snapshot(self, v: SimVessel) -> VehicleSnapshot:
        row = self.x[v.index]
        ap = v.autopilot
        errors = v.parser.stats.bad_frames + v.parser.stats.unknown_ids
        return VehicleSnapshot(
            self.t_s,
            row[0],
            row[1],
            row[2],
            row[3],
            row[4],
            row[5],
            v.home[0],
            v.home[1],
            ap.throttle if ap.actuator_commands() != (0.0, 0.0) else 0.0,
            ap.base_mode(),
            int(ap.mode),
            ap.system_status(),
            errors,
            min(1000, round(1000 * self._busy_s / self._wall_s)),
        )

    def _emit_and_record(self) -> None:
        t = self.t_s
        if t + 1e-9 < self._next_event:
            return
        for v in self.vessels:
            snap: VehicleSnapshot | None = None
            for link in v.links:
                names = link.rates.due(t)
                if not names:
                    continue
                if snap is None:
                    snap = self._snapshot(v)
                for name in names:
                    data = encode_frame(
                        name, link.mav, snap, self.scenario.datum, self.unix_start_s
                    )
                    self._send_frame(v, link, data)
                    if name == "ODOMETRY" and not link.gcs:
                        # when it left, for the loop latency of the setpoint that answers it
                        sent = self._odom_sent[v.index]
                        sent[latency_tag(int(t * 1e6) * 1e-6)] = time.monotonic()
                        if len(sent) > 4096:
                            del sent[next(iter(sent))]
        if t + 1e-9 >= self.next_log_s:
            self.next_log_s += self.log_dt
            aux = np.array(
                [
                    (
                        self.model.commands[v.index, 0],
                        self.model.commands[v.index, 1],
                        float(abs(v.autopilot.throttle) >= 1.0 or abs(v.autopilot.steering) >= 1.0),
                        float(v.autopilot.mode),
                        float(v.autopilot.armed),
                        float(v.autopilot.failsafe),
                    )
                    for v in self.vessels
                ]
            )
            self._records.append((t, self.x.copy(), aux))
            self._unflushed += 1
        self._next_event = self._next_event_s()

    # ---- records --------------------------------------------------------------------------
    def _flush_records(self) -> None:
        if not self._records:
            return
        t = np.array([r[0] for r in self._records])
        truth = np.stack([r[1] for r in self._records])
        aux = np.stack([r[2] for r in self._records])
        self._records = []
        self._unflushed = 0
        self._all_t.extend(t.tolist())
        self._all_truth.append(truth)
        if not self._writers:
            return
        sc = self.scenario
        xb, yb = control_points(sc, truth)
        obs = obstacle_distances(sc, xb, yb)
        nearest = obs.min(axis=2) if obs.shape[2] else np.full(xb.shape, np.nan)
        for v, writer in zip(self.vessels, self._writers, strict=True):
            i = v.index
            cols = [t, *(truth[:, i, c] for c in range(6)), xb[:, i], yb[:, i]]
            cols += [aux[:, i, 0], aux[:, i, 1], aux[:, i, 2], nearest[:, i]]
            cols += [aux[:, i, 3], aux[:, i, 4], aux[:, i, 5]]
            if v.config.follower is not None:
                j = sc.index_of(v.config.follower.leader_id)
                cols.append(np.hypot(xb[:, j] - xb[:, i], yb[:, j] - yb[:, i]))
                cols.append(np.arctan2(yb[:, j] - yb[:, i], xb[:, j] - xb[:, i]))
            writer.append(np.column_stack(cols))

    def latency_stats(self) -> dict[str, dict[str, float]]:
        out = {}
        for v in self.vessels:
            samples = self.latency_s[v.index]
            if samples:
                ms = np.array(samples) * 1e3
                out[str(v.config.id)] = {
                    "p50_ms": float(np.percentile(ms, 50)),
                    "p99_ms": float(np.percentile(ms, 99)),
                    "max_ms": float(ms.max()),
                    "samples": len(samples),
                }
        return out

    def _write_summary(self) -> dict[str, object]:
        assert self.out_dir is not None
        t = np.array(self._all_t)
        truth = np.concatenate(self._all_truth)
        keep = t >= self.summary_from_s - 1e-9
        if keep.any():
            t = t[keep] - self.summary_from_s
            truth = truth[keep]
        extra: dict[str, object] = {
            "speedup": self.speedup,
            "wall_time_s": self._wall_s,
            "lag_events": self.lag_events,
            "autopilots": {
                str(v.config.id): {
                    "sysid": v.sysid,
                    "final_mode": v.autopilot.mode.name,
                    "armed": v.autopilot.armed,
                    "counters": dict(v.autopilot.counters),
                    "bad_frames": v.parser.stats.bad_frames,
                    "unknown_ids": v.parser.stats.unknown_ids,
                    "messages_in": v.parser.stats.messages,
                    "tlog_records": v.tlog.records if v.tlog else 0,
                }
                for v in self.vessels
            },
            "flood_dropped_datagrams": sum(ch.dropped_flood for ch in self.channels),
            "summary_from_s": self.summary_from_s,
            "loop_latency": self.latency_stats(),
        }
        if self.bus is not None:
            for vid, rows in sorted(self.bus.diag_rows.items()):
                if rows:
                    write_timeseries(self.out_dir / f"diag-{vid}.csv", DIAG_COLUMNS, np.array(rows))
            extra["radio"] = self.bus.stats()
            extra["controllers"] = {str(k): d for k, d in sorted(self.bus.diag.items())}
        summary = summarise(self.scenario, "sitl", t, truth, None, extra)
        write_summary(self.out_dir, summary)
        return summary


def _packer(sysid: int) -> MAVLink:
    mav = MAVLink(None, srcSystem=sysid, srcComponent=MAV.MAV_COMP_ID_AUTOPILOT1)
    return mav
