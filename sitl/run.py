"""``sitl run``: the fleet in real time (or sped up), each vessel behind its own MAVLink endpoint.

``FleetSim`` composes the parts: the truth model of every vessel (RK4 at the physics rate), one
``AutopilotEndpoint`` per vessel, the shared fleet GCS channel, the pacer (``sitl.clock``), the
Zenoh bus with the radio and sensors (``sitl.bus``) and the recorder (``sitl.recorder``).
Simulated time follows the wall clock times the speed-up; telemetry is scheduled on simulated
time and stamped with it. ``finish`` writes the summary; ``close`` releases every resource.

In lockstep (``lockstep=True``) no wall clock paces the run. Simulated time holds at 0 until
every companion is up and has asked for its ODOMETRY; from then on it moves to the next
telemetry or log event only once every living companion has said it is done with the last
ODOMETRY its vessel sent (``sim/lockstep/<id>``), or after ``lockstep_timeout_s`` of wall time
(counted per vessel: a companion that stops answering cannot freeze the fleet). What the
companions sent before saying so (setpoints, commands, states) is read first, and the radio
and sensors publish at each event, followed by the simulator's clock (``sim/lockstep/clock``).
Everything else is as in a paced run: endpoints, streams, logs.
"""

from __future__ import annotations

import logging
import math
import os
import selectors
import shutil
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from pymavlink.dialects.v20.ardupilotmega import MAVLink_message

from sitl.autopilot.endpoint import AutopilotEndpoint
from sitl.autopilot.link import UdpChannel
from sitl.autopilot.tlog import TlogWriter
from sitl.bus import DIAG_COLUMNS, BusSecurity, SimBus
from sitl.clock import SAME_INSTANT_S, Pacer, Ticks, steps_until
from sitl.dynamics.fleet import advance_compiled
from sitl.dynamics.vessel import KIND_HULL, KIND_SCHEDULE, KIND_VELOCITY
from sitl.keys import BusPlan, SigningPlan
from sitl.model import build_fleet_model, initial_fleet_state
from sitl.recorder import AUTOPILOT_COLUMNS, Recorder
from sitl.scenario import World
from sitl.summary import WALL_CLOCK, mark_uncontrolled, summarise, thrust_until_s
from sitl.supervisor import tree_cpu_s
from usvlink.bus.access import SIM_USER, load_credentials
from usvlink.errors import ScenarioError
from usvlink.mavlink.codec import DatagramParser
from usvlink.resources import Closing
from usvlink.rundir import (
    create_run_directory,
    gcs_tlog_path,
    output_log_path,
    setpoint_log_path,
    tlog_path,
    write_obstacles,
    write_scenario,
    write_summary,
    write_timeseries,
)
from usvlink.scenario import Endpoint

log = logging.getLogger(__name__)

#: Recorded samples, and the autopilots' setpoint and output rows, are written out about once
#: a second of simulated time (the tlogs each step).
FLUSH_EVERY_S = 1.0
#: The progress callback runs about four times a second.
PROGRESS_PERIOD_S = 0.25
PERMILLE = 1000
#: Lockstep: the longest wall wait for a companion's answer before time moves on without it.
LOCKSTEP_TIMEOUT_S = 1.0
#: Lockstep: the longest wall wait at t = 0 for every companion to ask for its telemetry.
LOCKSTEP_READY_S = 30.0
#: the selector key of the bus's wake-up pipe
WAKE_KEY = -2


class FleetSim(Closing):
    """The real-time fleet. Use as a context manager; ``run`` until done or told to stop."""

    def __init__(
        self,
        world: World,
        out_dir: Path | None,
        speedup: float = 1.0,
        bus: bool = True,
        summary_from_s: float = 0.0,
        signing: SigningPlan | None = None,
        bus_plan: BusPlan | None = None,
        dashboard_stream: bool = False,
        lockstep: bool = False,
        lockstep_timeout_s: float = LOCKSTEP_TIMEOUT_S,
    ) -> None:
        """``bus``: host the Zenoh router, radio and sensors (when the scenario has endpoints).
        ``dashboard_stream``: send the dashboard its own copy of the GCS stream
        (``[mavlink] dashboard_output``), so the operator's ground station has ``gcs_output``.
        ``summary_from_s``: the summary covers simulated time from here (the formation's start),
        with times shifted so that it reads 0. ``signing``: the vessels' MAVLink 2 keys (made
        in the run directory once it exists, when the plan says so). ``bus_plan``: secure the
        bus (credentials made in the run directory, the fleet's access control).
        ``lockstep``: advance on the companions' answers instead of the wall clock (above)."""
        if lockstep and (apart := world.booted_apart()) is not None:
            raise ScenarioError(
                apart[0],
                f"{apart[1]} s, but lockstep takes each companion's telemetry clock for the "
                "simulator's, so its autopilots boot together (0)",
            )
        self.world = world
        self.lockstep = lockstep
        self.lockstep_timeout_s = lockstep_timeout_s
        #: lockstep, per vessel id: the ODOMETRY samples time moved on from without its
        #: companion's answer (gone, or timed out), and the waits that timed out
        self.lockstep_missed: dict[int, int] = {}
        self.lockstep_timeouts: dict[int, int] = {}
        self.lockstep_steps = 0
        #: when simulated time ended: wall seconds since t = 0, and the CPU seconds of this
        #: process and its children then (None before a run)
        self.wall_end_s: float | None = None
        self.cpu_end_s: float | None = None
        self.out_dir = out_dir
        self.pacer = Pacer(speedup)
        self.want_bus = bus and bool(world.sim.router.listen)
        self.bus: SimBus | None = None
        self.summary_from_s = summary_from_s
        self.signing = signing or SigningPlan({})
        self.bus_plan = bus_plan
        self._made_run_directory = False
        self.dt = 1.0 / world.sim.physics_rate_hz
        self.log_dt = 1.0 / world.log_rate_hz
        self.model = build_fleet_model(world)
        # every vessel starts as a hull at its configured state; the leader follows its path
        # (kinematically) only while armed in AUTO
        self.model.kinds[:] = KIND_HULL
        self.x = initial_fleet_state(world)
        self.steps = 0
        self._logs = Ticks(self.log_dt)
        self.endpoints: list[AutopilotEndpoint] = []
        self._pending_channels: list[UdpChannel] = []
        self._index_of: dict[int, int] = {}  # vessel id: index
        self.by_sysid: dict[int, AutopilotEndpoint] = {}
        self.gcs_channel: UdpChannel | None = None
        #: the fleet GCS stream's own tlog: every vessel's frames out, every frame in, once
        self.gcs_tlog: TlogWriter | None = None
        self.gcs_parser = DatagramParser()
        self.want_dashboard_stream = dashboard_stream
        #: the dashboard's stream: sent only, never read (a monitor has nothing to command)
        self.dashboard_channel: UdpChannel | None = None
        self.recorder: Recorder | None = None
        self._selector = selectors.DefaultSelector()
        self._records: list[tuple[float, npt.NDArray[np.float64], npt.NDArray[np.float64]]] = []
        self._busy_s = 0.0
        self._next_event = 0.0
        self.dropped_no_target = 0
        self.closed = False
        # compile (or load from the cache) before any socket or clock starts
        advance_compiled(0.0, self.x.copy(), self.dt, 1, self.model)

    @property
    def t_s(self) -> float:
        return self.steps * self.dt

    @property
    def lag_events(self) -> int:
        return self.pacer.lag_events

    # ---- set-up and tear-down -------------------------------------------------------------
    def open(self) -> None:
        """Bind every endpoint, start the bus, open the run directory's writers."""
        world = self.world
        mv = world.fleet.mavlink
        out = self.out_dir
        # the UDP endpoints first; a later failure removes the run directory it made (__enter__)
        gcs = mv.gcs_endpoint
        if gcs is not None:
            self.gcs_channel = UdpChannel(
                "fleet GCS",
                Endpoint(mv.host, 0),
                destination=gcs,
                selector=self._selector,
                key=-1,
            )
            self._selector.register(self.gcs_channel.sock, selectors.EVENT_READ, -1)
        dashboard = mv.dashboard_endpoint
        if self.want_dashboard_stream and dashboard is not None:
            self.dashboard_channel = UdpChannel(
                "dashboard", Endpoint(mv.host, 0), destination=dashboard
            )
        channels = []
        for i, v in enumerate(world.fleet.vessels):
            port = world.fleet.mavlink_port(v.id)
            channel = UdpChannel(
                f"vessel {v.id}", Endpoint(mv.host, port), selector=self._selector, key=i
            )
            channels.append(channel)
            self._selector.register(channel.sock, selectors.EVENT_READ, i)
        self._pending_channels = channels
        security = None
        if out is not None:
            made = not out.exists()
            create_run_directory(out)
            self._made_run_directory = made
            write_scenario(out, world.fleet.source, world.resolved())
            write_obstacles(out, world.obstacle_table(), [o.id for o in world.obstacles])
            if self.bus_plan is not None:
                files = self.bus_plan.make()
                security = BusSecurity(load_credentials(files[SIM_USER]), files["dictionary"])
        if self.want_bus:
            self.bus = SimBus(world, security, lockstep=self.lockstep)
            if self.lockstep:
                self._selector.register(self.bus.wake_fd(), selectors.EVENT_READ, WAKE_KEY)
        keys = self.signing.keys()
        if self.gcs_channel is not None and out is not None:
            self.gcs_tlog = TlogWriter(gcs_tlog_path(out))
        for i, channel in enumerate(channels):
            vid = world.fleet.vessels[i].id
            tlog = tlog_path(out, vid) if out is not None else None
            setpoints = setpoint_log_path(out, vid) if out is not None else None
            outputs = output_log_path(out, vid) if out is not None else None
            endpoint = AutopilotEndpoint(
                world, i, channel, self.gcs_channel, tlog, keys.get(vid), self.gcs_tlog,
                self.dashboard_channel, setpoints, outputs,
            )  # fmt: skip
            self.endpoints.append(endpoint)
            self.by_sysid[endpoint.sysid] = endpoint
        self._pending_channels = []
        self._index_of = {v.id: k for k, v in enumerate(world.fleet.vessels)}
        self.recorder = Recorder(world, out, vessel_extra=AUTOPILOT_COLUMNS)

    def __enter__(self) -> FleetSim:
        try:
            return super().__enter__()
        except BaseException:
            # a bad start leaves no half-written run directory behind
            if self._made_run_directory and self.out_dir is not None:
                shutil.rmtree(self.out_dir, ignore_errors=True)
            raise

    def endpoint_lines(self) -> list[str]:
        lines = []
        for ep in self.endpoints:
            host, port = ep.own.channel.address
            lines.append(f"vessel {ep.vessel_id} (sysid {ep.sysid}): udp {host}:{port}")
        gcs = self.world.fleet.mavlink.gcs_endpoint
        if gcs is not None:
            lines.append(f"fleet GCS stream -> {gcs} (mavproxy.py --master=udpin:...)")
        if self.dashboard_channel is not None:
            lines.append(f"dashboard stream -> {self.world.fleet.mavlink.dashboard_endpoint}")
        return lines

    def close(self) -> None:
        """Flush the logs and release every socket and session. Idempotent."""
        if self.closed:
            return
        self.closed = True
        try:
            self._flush_records()
        finally:
            if self.recorder is not None:
                self.recorder.close()
            for ep in self.endpoints:
                ep.close()
            for channel in self._pending_channels:
                channel.close()
            if self.gcs_channel is not None:
                self.gcs_channel.close()
            if self.dashboard_channel is not None:
                self.dashboard_channel.close()
            if self.gcs_tlog is not None:
                self.gcs_tlog.close()
            self._selector.close()
            if self.bus is not None:
                self.bus.close()

    # ---- the loop -------------------------------------------------------------------------
    def run(
        self,
        duration_s: float | None,
        should_stop: Callable[[], bool],
        progress: Callable[[float, float], None] | None = None,
    ) -> None:
        """Run until ``duration_s`` of simulated time has passed or ``should_stop()``;
        ``progress(t_s, duration_s)`` about four times a second."""
        try:
            if self.lockstep:
                self._run_lockstep(duration_s, should_stop, progress)
            else:
                self._run_paced(duration_s, should_stop, progress)
        finally:
            # the run's span ends with its simulated time, not with the companions' shutdown
            self.wall_end_s = self.pacer.elapsed_s
            self.cpu_end_s = tree_cpu_s(os.getpid())

    def _run_paced(
        self,
        duration_s: float | None,
        should_stop: Callable[[], bool],
        progress: Callable[[float, float], None] | None,
    ) -> None:
        next_progress = 0.0
        self._start_clock()
        self._emit_and_record()
        ready: list[int] = []
        while not should_stop():
            if duration_s is not None and self.t_s >= duration_s - 1e-9:
                break
            busy0 = time.monotonic()
            self._receive(ready)
            for ep in self.endpoints:
                ep.update(self.t_s, self.x)
            self._advance_to(self.pacer.target_s(self.t_s, duration_s))
            end = duration_s if duration_s is not None else math.inf
            next_progress = self._publish_and_report(progress, end, next_progress)
            self._busy_s += time.monotonic() - busy0
            events = self._selector.select(self.pacer.wait_s(self.t_s + self.dt))
            ready = [key.data for key, _ in events]

    def _start_clock(self) -> None:
        """Simulated time starts now on the wall clock, and SYSTEM_TIME's epoch with it."""
        self.pacer.start(self.t_s)
        # SYSTEM_TIME's and the bus stamps' UTC of simulated t = 0: the autopilots boot
        # together, and their RTCs agree
        epoch_us = round((time.time() - self.t_s) * 1e6)
        for ep in self.endpoints:
            ep.utc_epoch_us = epoch_us
        if self.bus is not None:
            self.bus.utc_epoch_us = epoch_us

    def _publish_and_report(
        self,
        progress: Callable[[float, float], None] | None,
        end_s: float,
        next_progress: float,
    ) -> float:
        """After a step: the bus's deliveries, the tlogs and records flushed, the progress
        callback when due; the wall time it is next due."""
        if self.bus is not None:
            if not self.lockstep:  # lockstep ticks in _advance_to
                self.bus.tick(self.t_s, self.x)
            self.bus.take_diagnostics()
        for ep in self.endpoints:
            ep.flush()
        if len(self._records) * self.log_dt >= FLUSH_EVERY_S:
            self._flush_records()
        if progress is not None and time.monotonic() >= next_progress:
            next_progress = time.monotonic() + PROGRESS_PERIOD_S
            progress(self.t_s, end_s)
        return next_progress

    # ---- lockstep ---------------------------------------------------------------------------
    def _run_lockstep(
        self,
        duration_s: float | None,
        should_stop: Callable[[], bool],
        progress: Callable[[float, float], None] | None = None,
    ) -> None:
        if self.bus is None:
            raise RuntimeError("lockstep needs the Zenoh bus (its companions answer on it)")
        self._start_clock()  # in lockstep only for the wall time the summary reports
        self._await_telemetry_requests(should_stop)
        self._emit_and_record()
        next_progress = 0.0
        end = math.inf if duration_s is None else duration_s
        while not should_stop() and self.t_s < end - 1e-9:
            busy0 = time.monotonic()
            self._await_answers(should_stop)
            for ep in self.endpoints:
                ep.update(self.t_s, self.x)
            # at least one physics step: the next event, or the end
            steps = max(1, steps_until(self.t_s, min(self._next_event, end), self.dt))
            self._advance_to(self.t_s + steps * self.dt)
            self.lockstep_steps += 1
            next_progress = self._publish_and_report(progress, end, next_progress)
            self._busy_s += time.monotonic() - busy0
        if not should_stop():
            self._await_answers(should_stop)  # the last sample too: every companion ends on it

    def _all_keys(self) -> list[int]:
        return [*range(len(self.endpoints)), -1]

    def _await_telemetry_requests(self, should_stop: Callable[[], bool]) -> None:
        """Hold t = 0 until every living companion has asked for its ODOMETRY."""
        deadline = time.monotonic() + LOCKSTEP_READY_S
        while not should_stop() and time.monotonic() < deadline:
            self._receive(self._all_keys())
            alive = self.bus.alive() if self.bus is not None else set()
            waiting = [
                ep
                for ep in self.endpoints
                if ep.vessel_id in alive and not math.isfinite(ep.own.rates.interval_s["ODOMETRY"])
            ]
            if alive and not waiting:
                return
            self._selector.select(0.05)
            if self.bus is not None:
                self.bus.clear_wake()
        log.warning("lockstep: not every companion asked for its telemetry; starting anyway")

    def _awaited(self) -> dict[int, float]:
        """The last ODOMETRY time of every vessel that has sent one."""
        return {
            ep.vessel_id: ep.last_odometry_s for ep in self.endpoints if ep.last_odometry_s >= 0
        }

    def _await_answers(self, should_stop: Callable[[], bool]) -> None:
        """Until every living companion answered the last ODOMETRY (or the timeout); then what
        they sent before answering, which is already in the sockets, is read."""
        bus = self.bus
        assert bus is not None
        # the bus reads the answers itself, without waking on the vessels' sockets (a wake-up
        # for each setpoint would cost more than reading it). A companion's setpoint comes
        # before its answer, and over loopback UDP it is in the socket by the time the answer
        # is heard: each companion's socket is read once it has answered, while the others
        # still compute, and only the last ones' after the wait
        read: list[int] = []

        def on_answered(ids: list[int]) -> None:
            ks = [self._index_of[v] for v in ids if v in self._index_of]
            self._receive(ks, reschedule=False)  # once, by the reading after the wait
            read.extend(ks)

        late = bus.await_answers(self._awaited(), self.lockstep_timeout_s, should_stop, on_answered)
        if late:
            for vid in late:
                self.lockstep_timeouts[vid] = self.lockstep_timeouts.get(vid, 0) + 1
            log.warning(
                "lockstep: t = %.3f s: no answer from %s within %.1f s",
                self.t_s,
                late,
                self.lockstep_timeout_s,
            )
        self._receive([k for k in self._all_keys() if k not in read])
        for vid in bus.give_up():  # timed out or gone: time moves on without them
            self.lockstep_missed[vid] = self.lockstep_missed.get(vid, 0) + 1

    def _load_permille(self) -> int:
        return min(PERMILLE, round(PERMILLE * self._busy_s / self.pacer.elapsed_s))

    def _next_event_s(self) -> float:
        return min([self._logs.next_s, *(ep.next_due_s() for ep in self.endpoints)])

    def _advance_to(self, target_s: float) -> None:
        while self.t_s + 0.5 * self.dt <= target_s:
            if self._apply_commands():
                self._next_event = self._next_event_s()  # the read waited for is taken
            to_target = int((target_s - self.t_s) / self.dt + 1e-9)
            to_event = steps_until(self.t_s, self._next_event, self.dt)
            steps = max(1, min(to_target, to_event))
            self.x = advance_compiled(self.t_s, self.x, self.dt, steps, self.model)
            self.steps += steps
            if self.lockstep and self.bus is not None:
                # the radio and the clock before the telemetry: a companion woken by its
                # ODOMETRY finds the clock that says t already there, and does not sleep again
                self.bus.tick(self.t_s, self.x)
            self._emit_and_record()

    def _apply_commands(self) -> bool:
        """Every vessel's actuators from now; whether an autopilot read a new override (its
        next event moved)."""
        read = False
        for ep in self.endpoints:
            ap = ep.autopilot
            i = ep.index
            # first in Rover's tick, then the motors (set_servos)
            read = ap.read_radio(self.t_s) or read
            ap.step_motors(self.t_s)
            ep.note_output(self.t_s)
            self.model.commands[i, 0], self.model.commands[i, 1] = ap.actuator_commands()
            if ap.navigates:
                # GUIDED, RTL, LOITER, AUTO on a route: kinematic on the navigation's speed
                # and turn rate
                self.model.commands[i, 0], self.model.commands[i, 1] = ep.nav_velocity(
                    self.t_s, self.x
                )
                self.model.kinds[i] = KIND_VELOCITY
            elif ap.follows_path:
                if self.model.kinds[i] != KIND_SCHEDULE:
                    self.model.schedule_start_s[i] = ap.mission_start_s
                self.model.kinds[i] = KIND_SCHEDULE
            else:
                self.model.kinds[i] = KIND_HULL
        return read

    # ---- inbound --------------------------------------------------------------------------
    def _receive(self, ready: list[int], reschedule: bool = True) -> None:
        """Read the channels the last select() found readable; ``reschedule``: the next event
        is looked for again afterwards (a message may have changed a stream's rate)."""
        t = self.t_s
        load = self._load_permille()
        for k in ready:
            if k >= 0:
                self.endpoints[k].receive(t, self.x, load)
            elif k == WAKE_KEY:
                continue  # lockstep: an answer or a liveliness change, seen by the loop
            elif self.gcs_channel is not None:
                for addr, data in self.gcs_channel.receive():
                    for msg in self.gcs_parser.parse(data):
                        if self.gcs_tlog is not None:
                            self.gcs_tlog.add(bytes(msg.get_msgbuf()))
                        self.gcs_channel.trust(addr)
                        self._route_gcs(msg, data, t, load)
        if ready and reschedule:
            self._next_event = self._next_event_s()

    def _route_gcs(self, msg: MAVLink_message, data: bytes, t: float, load: int) -> None:
        """A message of the shared GCS stream to the vessel it targets; with signing on, the
        target's own parser verifies the datagram against that vessel's key."""
        target = getattr(msg, "target_system", getattr(msg, "target", None))
        if msg.get_type() == "HEARTBEAT":
            # a ground station's heartbeat reaches every vehicle on its link (the GCS failsafe
            # counts it); with signing each vessel has its own key, and a frame signed for one
            # is nobody else's
            recipients = [ep for ep in self.endpoints if ep.signing_key is None]
        elif target == 0 and msg.get_type() == "REQUEST_DATA_STREAM":
            recipients = self.endpoints
        elif target in self.by_sysid:
            recipients = [self.by_sysid[target]]
        else:
            self.dropped_no_target += 1
            return
        for ep in recipients:
            link = ep.gcs_link
            assert link is not None  # every vessel is on the stream this came in on
            if ep.signing_key is not None:
                ep.handle_datagram(data, link, t, self.x, load)
            else:
                ep.handle(msg, link, t, self.x, load)

    # ---- outbound and records ---------------------------------------------------------------
    def _emit_and_record(self) -> None:
        t = self.t_s
        if t + SAME_INSTANT_S < self._next_event:
            return
        load = self._load_permille()
        for ep in self.endpoints:
            # Rover's tick reads the RC input and moves the motors before its GCS task sends:
            # telemetry of a read's instant (RC_CHANNELS, VFR_HUD's throttle) reports that read
            ep.autopilot.read_radio(t)
            ep.autopilot.step_motors(t)
        # every vessel's own port first (its companion's ODOMETRY), then the fleet GCS stream,
        # from the same snapshot
        snaps = [ep.emit(t, self.x, load, gcs=False) for ep in self.endpoints]
        for ep, snap in zip(self.endpoints, snaps, strict=True):
            ep.emit(t, self.x, load, gcs=True, snap=snap)
        if self._logs.due(t):
            self._logs.advance()
            aux = np.array(
                [
                    (
                        self.model.commands[ep.index, 0],
                        self.model.commands[ep.index, 1],
                        float(max(map(abs, ep.autopilot.applied_fractions())) >= 1.0),
                        float(ep.autopilot.mode),
                        float(ep.autopilot.armed),
                        float(ep.autopilot.failsafe),
                    )
                    for ep in self.endpoints
                ]
            )
            self._records.append((t, self.x.copy(), aux))
        self._next_event = self._next_event_s()

    def _flush_records(self) -> None:
        """The time series since the last call to the recorder, the autopilots' setpoint and
        output rows to their files."""
        for ep in self.endpoints:
            ep.flush_records()
        if not self._records or self.recorder is None:
            return
        t = np.array([r[0] for r in self._records])
        truth = np.stack([r[1] for r in self._records])
        aux = np.stack([r[2] for r in self._records])
        self._records = []
        self.recorder.append(t, truth, aux[:, :, 0:2], aux[:, :, 2], vessel_extra=aux[:, :, 3:6])

    def latency_stats(self) -> dict[str, dict[str, float]]:
        out = {}
        for ep in self.endpoints:
            stats = ep.latency_stats()
            if stats is not None:
                out[str(ep.vessel_id)] = stats
        return out

    # ---- the summary ------------------------------------------------------------------------
    def finish(self, supervision: dict[str, Any] | None = None) -> dict[str, object] | None:
        """Write the diagnostics and ``summary.json`` from everything recorded; the summary.
        ``supervision``: what the fleet launcher saw of the companions (``Supervisor.report``)."""
        self._flush_records()
        if self.out_dir is None or self.recorder is None or self.recorder.samples == 0:
            return None
        t, truth, applied = self.recorder.history()
        keep = t >= self.summary_from_s - 1e-9
        if keep.any():
            t = t[keep] - self.summary_from_s
            truth = truth[keep]
            applied = applied[keep]
        channels = [ep.own.channel for ep in self.endpoints]
        if self.gcs_channel is not None:
            channels.append(self.gcs_channel)
        wall_s = self.wall_end_s if self.wall_end_s is not None else self.pacer.elapsed_s
        wall: dict[str, Any] = {
            "wall_time_s": wall_s,
            "sim_per_wall": self.t_s / wall_s,
            # CPU seconds of the simulator and its companions from their start to the end of
            # simulated time (bench/lockstep.py takes the span's share of it)
            "cpu_s": self.cpu_end_s,
            "lag_events": self.lag_events,
            "loop_latency": self.latency_stats(),
            "link_traffic": {str(ep.vessel_id): ep.traffic() for ep in self.endpoints},
        }
        extra: dict[str, object] = {
            "speedup": self.pacer.speedup,
            WALL_CLOCK: wall,
            "autopilots": {
                str(ep.vessel_id): ep.stats(self.summary_from_s) for ep in self.endpoints
            },
            "flood_dropped_datagrams": sum(ch.dropped_flood for ch in channels),
            "summary_from_s": self.summary_from_s,
            "actuation_delay_ms": {
                str(ep.vessel_id): stats
                for ep in self.endpoints
                if (stats := ep.actuation_delay_stats()) is not None
            },
        }
        if self.bus is not None:
            for vid, rows in sorted(self.bus.diag_rows.items()):
                if rows:
                    write_timeseries(self.out_dir / f"diag-{vid}.csv", DIAG_COLUMNS, np.array(rows))
            extra["radio"] = self.bus.stats()
            controllers = {str(k): dict(d) for k, d in sorted(self.bus.diag.items())}
            # the companions' own latency measurements are wall-clock figures
            wall["controller_latency_ms"] = {
                k: {q: d.pop(f"latency_ms_{q}", None) for q in ("p50", "p99")}
                for k, d in controllers.items()
            }
            # UTC minus each autopilot's telemetry clock: the simulated RTCs start on the wall
            # clock's UTC
            wall["utc_offset_us"] = {
                k: d.pop("utc_offset_us", None) for k, d in controllers.items()
            }
            extra["controllers"] = controllers
            # as the offline summary has it: per follower, from the companions' diagnostics
            extra["leader_age_used_ms"] = {
                str(k): d.get("leader_age_used_ms")
                for k, d in sorted(self.bus.diag.items())
                if d.get("role") != "leader"
            }
        if self.lockstep:
            extra["lockstep"] = {
                "events": self.lockstep_steps,
                "missed_answers": {str(k): n for k, n in sorted(self.lockstep_missed.items())},
                "timeouts": {str(k): n for k, n in sorted(self.lockstep_timeouts.items())},
                "timeout_s": self.lockstep_timeout_s,
            }
        if supervision is not None:
            # what each vessel without its companion did, from the record
            index = {ep.vessel_id: ep.index for ep in self.endpoints}
            for span in supervision.get("uncontrolled", []):
                k = index.get(span["vessel"])
                if k is not None and len(t):
                    span["thrust_until_s"] = thrust_until_s(span, t, applied[:, k])
            extra.update(supervision)
        for ep in self.endpoints:
            ep.save_parameters(self.out_dir / f"vessel-{ep.vessel_id}.parm")
        summary = summarise(self.world, "sitl", t, truth, None, extra, applied)
        mark_uncontrolled(summary)
        write_summary(self.out_dir, summary)
        return summary
