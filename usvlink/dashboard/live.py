"""The dashboard's I/O: what it hears (Zenoh, the MAVLink GCS stream) and the live screen.

``Collector`` gathers, from Zenoh and MAVLink threads, the latest of everything; ``snapshot``
turns that into an immutable ``FleetSnapshot``; ``run_dashboard`` refreshes a rich ``Live``
layout built once, at 5 Hz, until stopped or ``q`` is pressed.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import logging
import math
import select
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import zenoh
from rich.console import Console
from rich.live import Live

from usvlink.bus import keys
from usvlink.bus.codec import (
    ObstacleReport,
    PayloadError,
    VesselState,
    decode_diag,
    decode_obstacles,
    decode_state,
)
from usvlink.bus.subscriptions import Subscriptions
from usvlink.dashboard.model import AlarmLog, FleetSnapshot, Severity, events_between
from usvlink.dashboard.render import build_layout, update_layout
from usvlink.dashboard.snapshot import Heard, MavHeard, build_snapshot
from usvlink.mavlink.codec import MAV, mode_name
from usvlink.mavlink.link import open_mavlink2
from usvlink.scenario import Scenario

log = logging.getLogger(__name__)
REFRESH_HZ = 5.0
#: Receive times kept per vessel for the state rate, and the window the rate is taken over.
STATE_STAMPS = 400
RATE_WINDOW_S = 2.0
#: MAVLink receive times kept per vessel; sequence numbers wrap at 256.
MAV_STAMPS = 2000
SEQ_MODULUS = 256
#: Fewer frames than this and the loss is not shown.
MIN_FRAMES_FOR_LOSS = 20
#: (wall, fleet time) pairs kept for the run's speed.
SPEED_SAMPLES = 50
#: The dashboard's own MAVLink system id (a GCS id that no vessel uses).
DASHBOARD_SYSID = 250
MAVLINK_POLL_S = 0.2
#: The leader's trail on the map: a point every this many metres, this many at most.
TRAIL_STEP_M = 0.25
TRAIL_POINTS = 400


@dataclass
class _MavStats:
    last_heartbeat: float | None = None
    mode: str = "?"
    armed: bool = False
    failsafe: bool = False
    stamps: deque[float] = field(default_factory=lambda: deque(maxlen=MAV_STAMPS))
    last_seq: int | None = None
    received: int = 0
    lost: int = 0


class Collector:
    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.lock = threading.Lock()
        self.states: dict[int, VesselState] = {}
        self.state_wall: dict[int, deque[float]] = {
            v.id: deque(maxlen=STATE_STAMPS) for v in scenario.vessels
        }
        self.obstacles: dict[int, ObstacleReport] = {}
        self.diag: dict[int, dict[str, Any]] = {}
        self.alive: set[int] = set()
        self.mav: dict[int, _MavStats] = {v.sysid: _MavStats() for v in scenario.vessels}
        self.bad_payloads = 0
        self.fleet_time: deque[tuple[float, float]] = deque(maxlen=SPEED_SAMPLES)
        self.leader_ids = {v.id for v in scenario.vessels if v.follower is None}
        self.trail: deque[tuple[float, float]] = deque(maxlen=TRAIL_POINTS)
        self.notes: list[str] = []
        self.first_stamp_s: float | None = None  # what the dashboard's t counts from

    # Zenoh threads ---------------------------------------------------------------------------
    def on_state(self, sample: zenoh.Sample) -> None:
        try:
            s = decode_state(sample.payload.to_bytes())
        except PayloadError:
            with self.lock:
                self.bad_payloads += 1
            return
        with self.lock:
            self.states[s.vessel_id] = s
            if self.first_stamp_s is None:
                self.first_stamp_s = s.stamp_s
            if s.vessel_id in self.state_wall:
                self.state_wall[s.vessel_id].append(time.monotonic())
            if s.vessel_id in self.leader_ids:
                last = self.trail[-1] if self.trail else None
                if last is None or math.dist(last, (s.north_m, s.east_m)) >= TRAIL_STEP_M:
                    self.trail.append((s.north_m, s.east_m))

    def on_obstacles(self, sample: zenoh.Sample) -> None:
        try:
            report = decode_obstacles(sample.payload.to_bytes())
        except PayloadError:
            with self.lock:
                self.bad_payloads += 1
            return
        with self.lock:
            self.obstacles[report.vessel_id] = report

    def on_diag(self, sample: zenoh.Sample) -> None:
        try:
            d = decode_diag(sample.payload.to_bytes())
        except PayloadError:
            with self.lock:
                self.bad_payloads += 1
            return
        vid = d.get("vessel")
        if isinstance(vid, int):
            with self.lock:
                self.diag[vid] = d

    def on_alive(self, sample: zenoh.Sample) -> None:
        vid = keys.vessel_of(str(sample.key_expr))
        if vid is None:
            return
        with self.lock:
            if sample.kind == zenoh.SampleKind.PUT:
                self.alive.add(vid)
            else:
                self.alive.discard(vid)

    # MAVLink thread --------------------------------------------------------------------------
    def on_mavlink(self, msg: Any) -> None:
        st = self.mav.get(msg.get_srcSystem())
        if st is None or msg.get_srcComponent() != 1:
            return
        now = time.monotonic()
        with self.lock:
            st.stamps.append(now)
            st.received += 1
            seq = msg.get_seq()
            if st.last_seq is not None:
                st.lost += (seq - st.last_seq - 1) % SEQ_MODULUS
            st.last_seq = seq
            if msg.get_type() == "HEARTBEAT":
                st.last_heartbeat = now
                st.mode = mode_name(msg.custom_mode)
                st.armed = bool(msg.base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED)
                st.failsafe = msg.system_status == MAV.MAV_STATE_CRITICAL

    # snapshot -------------------------------------------------------------------------------
    def snapshot(self, events: tuple[str, ...] = ()) -> FleetSnapshot:
        """What the dashboard shows now: a copy of what was heard, judged by ``build_snapshot``."""
        now = time.monotonic()
        with self.lock:
            heard = Heard(
                now_s=now,
                states=dict(self.states),
                diag={k: dict(v) for k, v in self.diag.items()},
                obstacles=dict(self.obstacles),
                alive=frozenset(self.alive),
                mavlink={k: _heard(v, now) for k, v in self.mav.items()},
                state_rates_hz={k: _rate(w, now) for k, w in self.state_wall.items()},
                trail=tuple(self.trail),
                first_stamp_s=self.first_stamp_s,
            )
            notes = tuple(self.notes)
        fleet_t = heard.fleet_time_s
        if fleet_t is not None:
            self.fleet_time.append((now, fleet_t))
        return build_snapshot(self.scenario, heard, tuple(self.fleet_time), events, notes)


def _heard(st: _MavStats, now: float) -> MavHeard:
    return MavHeard(
        st.last_heartbeat, st.mode, st.armed, st.failsafe, _rate(st.stamps, now), _loss(st)
    )


def _rate(stamps: deque[float], now: float, window_s: float = RATE_WINDOW_S) -> float:
    recent = [s for s in stamps if now - s <= window_s]
    return len(recent) / window_s


def _loss(st: _MavStats) -> float | None:
    total = st.received + st.lost
    return None if total < MIN_FRAMES_FOR_LOSS else 100.0 * st.lost / total


@contextlib.contextmanager
def _cbreak() -> Iterator[bool]:
    """Single-key input on a terminal; yields whether keys can be read."""
    if not sys.stdin.isatty():
        yield False
        return
    import termios
    import tty

    fd = sys.stdin.fileno()
    old = termios.tcgetattr(fd)
    try:
        tty.setcbreak(fd)
        yield True
    finally:
        termios.tcsetattr(fd, termios.TCSADRAIN, old)


def _mavlink_reader(url: str, collector: Collector, stop: threading.Event) -> None:
    try:
        conn = open_mavlink2(url, DASHBOARD_SYSID, 0)
    except OSError as exc:
        with collector.lock:
            collector.notes.append(f"MAVLink {url}: {exc.strerror}")
        return
    try:
        while not stop.is_set():
            msg = conn.recv_match(blocking=True, timeout=MAVLINK_POLL_S)
            if msg is not None and msg.get_type() != "BAD_DATA":
                collector.on_mavlink(msg)
    finally:
        conn.close()


class _Bus:
    """Opens the Zenoh session in a thread (a client waits for its router) and subscribes.

    ``close`` may come before the session is open (the dashboard quit while waiting): the
    opening thread then closes what it opened itself. No session, subscriber or callback
    outlives ``close`` (``usvlink.bus.subscriptions``), so no Zenoh thread calls into the
    interpreter while it shuts down."""

    def __init__(self, open_session: Callable[[], zenoh.Session], collector: Collector) -> None:
        self.session: zenoh.Session | None = None
        self.subs: Subscriptions | None = None
        self.collector = collector
        self._lock = threading.Lock()
        self._closed = False
        collector.notes.append("connecting to Zenoh")
        self._thread = threading.Thread(target=self._open, args=(open_session,), daemon=True)
        self._thread.start()

    def _open(self, open_session: Callable[[], zenoh.Session]) -> None:
        try:
            session = open_session()
        except Exception as exc:  # no credentials, no router: say so on the screen
            with self.collector.lock:
                self.collector.notes.append(f"Zenoh: {exc}")
            return
        c = self.collector
        with self._lock:
            if self._closed:
                session.close()
                return
            subs = Subscriptions(session)
            subs.subscribe(keys.ALL_STATES, c.on_state)
            subs.subscribe(keys.ALL_DIAG, c.on_diag)
            subs.subscribe(keys.ALL_OBSTACLES, c.on_obstacles)
            subs.liveliness(keys.ALL_ALIVE, c.on_alive)
            self.subs = subs
            self.session = session
        with c.lock:
            if "connecting to Zenoh" in c.notes:
                c.notes.remove("connecting to Zenoh")

    def close(self, timeout_s: float = 2.0) -> None:
        with self._lock:
            self._closed = True
            subs, session = self.subs, self.session
            self.subs, self.session = None, None
        if subs is not None:
            subs.close()
        if session is not None:
            session.close()
        self._thread.join(timeout=timeout_s)


def run_dashboard(
    scenario: Scenario,
    open_session: Callable[[], zenoh.Session],
    mavlink_url: str | None,
    should_stop: Callable[[], bool],
    console: Console | None = None,
    export_svg: Path | None = None,
) -> None:
    """Show the fleet until ``should_stop()`` or ``q``; ``export_svg``: save the last frame
    there as an SVG picture (rich's own export)."""
    collector = Collector(scenario)
    bus = _Bus(open_session, collector)
    stop = threading.Event()
    reader = None
    if mavlink_url:
        reader = threading.Thread(
            target=_mavlink_reader, args=(mavlink_url, collector, stop), daemon=True
        )
        reader.start()
    console = console or Console()
    layout = build_layout()
    events: deque[str] = deque(maxlen=200)
    previous: FleetSnapshot | None = None
    log = AlarmLog()
    started = time.monotonic()
    try:
        with (
            _cbreak() as keys_ok,
            Live(layout, console=console, screen=True, auto_refresh=False) as live,
        ):
            while not should_stop():
                snap = collector.snapshot(tuple(events))
                t_now = snap.sim_time_s
                if t_now is None:
                    t_now = time.monotonic() - started
                events.extend(events_between(previous, snap) + log.update(snap, t_now))
                snap = dataclasses.replace(
                    snap,
                    events=tuple(events),
                    alarm_count=log.count(),
                    warning_count=log.count(Severity.WARNING),
                    alarm_since_s=log.oldest_since(),
                )
                previous = snap
                update_layout(layout, snap, console.width, console.height)
                live.refresh()
                if keys_ok:
                    ready, _, _ = select.select([sys.stdin], [], [], 1.0 / REFRESH_HZ)
                    if ready and sys.stdin.read(1).lower() == "q":
                        break
                else:
                    time.sleep(1.0 / REFRESH_HZ)
    finally:
        stop.set()
        if reader is not None:
            reader.join(timeout=1.0)
        bus.close()
    if export_svg is not None and previous is not None:
        save_svg(previous, console.width, console.height, export_svg)


def save_svg(snap: FleetSnapshot, width: int, height: int, path: Path) -> None:
    """One frame of the dashboard as an SVG picture of a ``width`` x ``height`` terminal."""
    recorder = Console(
        width=width, height=height, record=True, force_terminal=True, color_system="truecolor",
        file=io.StringIO(),
    )  # fmt: skip
    layout = build_layout()
    update_layout(layout, snap, width, height)
    recorder.print(layout)
    recorder.save_svg(str(path), title=f"usvlink dashboard: {snap.scenario}")
