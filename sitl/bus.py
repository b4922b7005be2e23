"""The simulator's side of the Zenoh bus: router session, radio relay, obstacle sensors.

Zenoh delivers in its own threads; callbacks only queue what arrives. ``tick`` runs in the
simulator loop with the simulated time and the truth, decides what the radio delivers and
publishes it, and publishes the sensors' detections at their rate.
"""

from __future__ import annotations

import contextlib
import logging
import os
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import zenoh

from sitl.clock import Ticks
from sitl.radio import Radio
from sitl.scenario import World
from sitl.sensors import detections, positions_of
from usvlink.bus import keys
from usvlink.bus.access import Credentials, fleet_acl
from usvlink.bus.codec import (
    OBSTACLES_ENCODING,
    STATE_ENCODING,
    TICK_ENCODING,
    LockstepTick,
    ObstacleReport,
    PayloadError,
    decode_diag,
    decode_state,
    decode_tick,
    encode_obstacles,
    encode_tick,
)
from usvlink.bus.lockstep import Nudger
from usvlink.bus.session import BusConfig, open_session
from usvlink.bus.subscriptions import Subscriptions
from usvlink.companion.fleettime import on_clock_s, to_utc_s
from usvlink.companion.policy import LinkState
from usvlink.errors import EndpointError

log = logging.getLogger(__name__)

#: lockstep: states kept for the loop between its reads (a few each sample; a flood's oldest go)
STATE_RING = 4096
#: diagnostics held for the loop between its reads (it reads them every step)
DIAG_RING = 4096
#: how often the wait for the companions' last diagnostics looks again
FINAL_DIAG_POLL_S = 0.02

#: ODOMETRY carries whole microseconds (truncated), so an answer may name its sample 1 us early
ANSWER_TOLERANCE_S = 2e-6

_STATE_ENCODING = zenoh.Encoding(STATE_ENCODING)
_OBSTACLES_ENCODING = zenoh.Encoding(OBSTACLES_ENCODING)


@dataclass(frozen=True)
class BusSecurity:
    """The router's own credentials and the dictionary of everyone it admits."""

    router: Credentials
    dictionary: Path


#: Columns of DIR/diag-<id>.csv: the companions' diagnostics as the simulator heard them.
DIAG_COLUMNS = [
    "t_s",
    "link_ok",
    "leader_age_s",
    "obstacle_age_s",
    "telemetry_rate_hz",
    "latency_ms_p50",
    "latency_ms_p99",
    "bad_payloads",
    "tau_u_n",
    "tau_r_nm",
    "distance_m",
    # the formation errors and their funnels (the diagnostics' errors and bounds lists)
    "e1",
    "e2",
    "rho_upper_m",
    "rho_lower_m",
    "rho2",
]
#: (column, diagnostics list, index) of the columns taken from lists
_LISTED = (
    ("e1", "errors", 0),
    ("e2", "errors", 1),
    ("rho_upper_m", "bounds", 0),
    ("rho_lower_m", "bounds", 1),
    ("rho2", "bounds", 2),
)
_LINK_CODES: dict[str, float] = {LinkState.OK.value: 1.0, LinkState.LOST.value: 0.0}


def diag_row(d: dict[str, Any]) -> tuple[float, ...]:
    def num(key: str) -> float:
        value = d.get(key)
        return float(value) if isinstance(value, int | float) else float("nan")

    def listed(key: str, index: int) -> float:
        values = d.get(key)
        if not isinstance(values, list) or len(values) <= index:
            return float("nan")
        value = values[index]
        ok = isinstance(value, int | float) and not isinstance(value, bool)
        return float(value) if ok else float("nan")

    link = _LINK_CODES.get(str(d.get("link")), float("nan"))
    plain = DIAG_COLUMNS[2 : len(DIAG_COLUMNS) - len(_LISTED)]
    return (
        num("t_s"),
        link,
        *(num(k) for k in plain),
        *(listed(key, index) for _, key, index in _LISTED),
    )


class SimBus:
    def __init__(
        self, world: World, security: BusSecurity | None = None, lockstep: bool = False
    ) -> None:
        """``security``: authenticate every session and apply the fleet's access control.
        ``lockstep``: take samples in Zenoh's receiving thread in the order sent, read the
        companions' states in ``await_answers``, hear their done ticks, and publish the
        simulator's clock after each ``tick``. ``wake_fd`` becomes readable when a companion
        comes or goes."""
        self.world = world
        self.lockstep = lockstep
        #: lockstep: the newest sample time each companion said it is done with
        self.done_s: dict[int, float] = {}
        #: lockstep: the sample time each vessel's companion is awaited for (``expect``)
        self._awaited: dict[int, float] = {}
        self._answers = threading.Lock()  # done_s, _awaited and _alive, across Zenoh's threads
        self._wake_r, self._wake_w = os.pipe()
        os.set_blocking(self._wake_r, False)
        os.set_blocking(self._wake_w, False)
        self.ids = [v.id for v in world.fleet.vessels]
        self.index = {vid: k for k, vid in enumerate(self.ids)}
        r = world.sim.radio
        self.radio = Radio(world.radio_range_m(), r.link_model())
        self._inbox: queue.SimpleQueue[tuple[str, bytes]] = queue.SimpleQueue()
        self._alive: set[int] = set()
        self.diag: dict[int, dict[str, Any]] = {}
        self.diag_rows: dict[int, list[tuple[float, ...]]] = {}
        self._sensor_scans = Ticks(1.0 / world.sim.sensors.obstacle_rate_hz)
        self._sensor_seq = 0
        #: UTC of simulated t = 0 in microseconds, as the autopilots' RTCs have it (set at the
        #: run's start): the obstacle reports' stamps, and the lockstep answers' times
        self.utc_epoch_us = round(time.time() * 1e6)
        listen = world.sim.router.listen
        try:
            self.session = open_session(
                BusConfig(
                    mode="router",
                    connect=(),
                    listen=listen,
                    credentials=None if security is None else security.router,
                    dictionary_file=None if security is None else str(security.dictionary),
                    access_control=None
                    if security is None
                    else fleet_acl([v.id for v in world.fleet.vessels]),
                )
            )
        except zenoh.ZError as exc:
            where = ", ".join(listen)
            raise EndpointError(f"zenoh router cannot listen on {where}: {exc}") from exc
        self._subs = Subscriptions(self.session, in_order=lockstep)
        #: lockstep: the companions' states (their answers), read by the loop that waits for
        #: them (``await_answers``) from a ring buffer in Zenoh, not through a callback that
        #: takes the GIL in Zenoh's thread (usvlink/bus/lockstep.py says why); a flood drops
        #: the oldest instead of holding Zenoh's thread
        self._states: Any = None
        self._pubs: dict[str, zenoh.Publisher] = {}
        #: (receiver index, sender's key) -> the publisher the radio relays it on
        self._relays: dict[tuple[int, str], zenoh.Publisher] = {}
        self._nudger: Nudger | None = None
        if lockstep:
            self._states = self.session.declare_subscriber(
                keys.ALL_STATES, zenoh.handlers.RingChannel(STATE_RING)
            )
            self._nudger = Nudger(self.session, keys.STATES_NUDGE)
        else:
            self._subs.subscribe(keys.ALL_STATES, self._on_state)
        #: the companions' diagnostics, read by the simulator's loop (``take_diagnostics``)
        #: from a ring buffer in Zenoh, not in a callback: one in Zenoh's thread takes the GIL
        #: from the loop, and in lockstep a companion says them after its answer, while the
        #: loop steps
        self._diags = self.session.declare_subscriber(
            keys.ALL_DIAG, zenoh.handlers.RingChannel(DIAG_RING)
        )
        self._subs.liveliness(keys.ALL_ALIVE, self._on_alive)
        if lockstep:
            self._subs.subscribe(keys.ALL_LOCKSTEP_DONE, self._on_done)
            self._pub_clock = self.session.declare_publisher(
                keys.LOCKSTEP_CLOCK,
                encoding=zenoh.Encoding(TICK_ENCODING),
                # for the companions: this session's own subscription to the done ticks
                # matches the clock's key too, and would take each tick in a callback
                allowed_destination=zenoh.Locality.REMOTE,
            )

    # zenoh threads (and, in lockstep, the loop reading the states) ----------------------
    def _on_state(self, sample: zenoh.Sample) -> None:
        key, payload = str(sample.key_expr), sample.payload.to_bytes()
        if self.lockstep and not payload:
            return  # a nudge (``await_answers``)
        self._inbox.put((key, payload))
        if self.lockstep:
            # a companion's state is its last act for a sample: its answer to it
            try:
                state = decode_state(payload)
            except PayloadError:
                return  # relayed as it came (its receivers judge it); no answer
            if key == keys.state(state.vessel_id):
                # its UTC stamp back on the simulator's clock: the sample's time to the us
                self._answered(state.vessel_id, on_clock_s(state.stamp_s, self.utc_epoch_us))

    def take_diagnostics(self) -> None:
        """The diagnostics heard since the last call, each vessel's in the order it said them:
        the newest in ``diag``, every one a row of ``diag_rows``."""
        while (sample := self._diags.try_recv()) is not None:
            vid = keys.vessel_of(str(sample.key_expr))
            try:
                if vid is None:
                    continue
                d = decode_diag(sample.payload.to_bytes())
            except PayloadError:
                continue
            self.diag[vid] = d
            self.diag_rows.setdefault(vid, []).append(diag_row(d))

    def await_final_diagnostics(self, ids: set[int], timeout_s: float) -> set[int]:
        """Wait until each companion of ``ids`` has said its last diagnostics (on its way out,
        with the counters of its whole life); the ids still missing after ``timeout_s``."""

        def missing() -> set[int]:
            self.take_diagnostics()
            return {v for v in ids if not self.diag.get(v, {}).get("final")}

        deadline = time.monotonic() + timeout_s
        while (left := missing()) and time.monotonic() < deadline:
            time.sleep(FINAL_DIAG_POLL_S)  # at the end of a run, once: no loop to wake
        return left

    def _on_alive(self, sample: zenoh.Sample) -> None:
        vid = keys.vessel_of(str(sample.key_expr))
        if vid is None:
            return
        with self._answers:
            if sample.kind == zenoh.SampleKind.PUT:
                self._alive.add(vid)
            else:
                self._alive.discard(vid)
        self._wake()
        if self._nudger is not None:
            self._nudger.nudge()  # one gone is no longer waited for

    def _on_done(self, sample: zenoh.Sample) -> None:
        try:
            tick = decode_tick(sample.payload.to_bytes())
        except PayloadError:
            return
        if str(sample.key_expr) != keys.lockstep_done(tick.vessel_id):
            return  # a tick for another vessel than its key names
        self._answered(tick.vessel_id, tick.t_s)
        if self._nudger is not None:
            self._nudger.nudge()  # the waiting loop looks again

    def _answered(self, vid: int, t_s: float) -> None:
        with self._answers:
            self.done_s[vid] = max(self.done_s.get(vid, -1.0), t_s)

    def await_answers(
        self,
        awaited: dict[int, float],
        timeout_s: float,
        should_stop: Callable[[], bool],
        on_answered: Callable[[list[int]], None] | None = None,
    ) -> list[int]:
        """Lockstep: read the companions' states until each vessel's living companion of
        ``awaited`` (id: its sample time) has answered, or ``should_stop()``; the ids still
        unanswered when ``timeout_s`` of wall time has passed, else []. ``on_answered(ids)``:
        called with the ids that have just answered while others are still awaited."""
        assert self._states is not None and self._nudger is not None
        missing = self.expect(awaited)
        deadline = time.monotonic() + timeout_s
        while missing:
            if on_answered is not None:
                answered = [v for v in awaited if v not in missing]
                if answered:
                    on_answered(answered)
                    awaited = {v: t for v, t in awaited.items() if v in missing}
            sample = self._nudger.recv(self._states, deadline, should_stop)
            if sample is None:
                return [] if should_stop() else missing
            self._on_state(sample)
            missing = self.missing()
        return []

    def _take_queued_states(self) -> None:
        """Lockstep: states that came after the last answer, into the inbox."""
        if self._states is None:
            return
        while (sample := self._states.try_recv()) is not None:
            self._on_state(sample)

    def expect(self, awaited: dict[int, float]) -> list[int]:
        """Lockstep: await each vessel's companion's answer to its sample at ``awaited[id]``.
        The ids whose living companion has not answered yet."""
        with self._answers:
            self._awaited = dict(awaited)
            return self._missing_locked()

    def missing(self) -> list[int]:
        """The awaited ids whose living companion has not answered yet."""
        with self._answers:
            return self._missing_locked()

    def give_up(self) -> list[int]:
        """Time moves on: every awaited companion that has not answered, living or not, is
        taken as done with its sample (counted once); their ids."""
        with self._answers:
            late = self._unanswered_locked()
            for v, t in late:
                self.done_s[v] = t
            return [v for v, _ in late]

    def _missing_locked(self) -> list[int]:
        return [v for v, _ in self._unanswered_locked() if v in self._alive]

    def _unanswered_locked(self) -> list[tuple[int, float]]:
        done = self.done_s
        return [
            (v, t) for v, t in self._awaited.items() if done.get(v, -1.0) < t - ANSWER_TOLERANCE_S
        ]

    def _wake(self) -> None:
        with contextlib.suppress(BlockingIOError):  # already readable
            os.write(self._wake_w, b"x")

    def wake_fd(self) -> int:
        return self._wake_r

    def clear_wake(self) -> None:
        with contextlib.suppress(BlockingIOError):  # empty
            while os.read(self._wake_r, 4096):
                pass

    def alive(self) -> set[int]:
        with self._answers:
            return set(self._alive)

    # simulator loop ----------------------------------------------------------------------
    def tick(self, t_s: float, truth: npt.NDArray[np.float64]) -> None:
        self._take_queued_states()
        positions = positions_of(truth)
        while True:
            try:
                key, payload = self._inbox.get_nowait()
            except queue.Empty:
                break
            vid = keys.vessel_of(key)
            if vid is None or vid not in self.index:
                continue
            self.radio.offer(self.index[vid], key, payload, t_s, positions)
        relays = self._relays
        for d in self.radio.due(t_s):
            relay = relays.get((d.receiver, d.key))
            if relay is None:
                # the radio relays states only (its one subscription), under their own encoding
                heard = keys.heard(keys.radio_prefix(self.ids[d.receiver]), d.key)
                relay = relays[d.receiver, d.key] = self._publisher(heard, _STATE_ENCODING)
            relay.put(d.payload)
        if self._sensor_scans.due(t_s):
            self._sensor_scans.advance()
            self._publish_detections(t_s, truth)
        if self.lockstep:
            # after everything due up to t_s, on the same session: heard after them
            self._pub_clock.put(encode_tick(LockstepTick(0, t_s)))

    def _publish_detections(self, t_s: float, truth: npt.NDArray[np.float64]) -> None:
        obstacles = self.world.obstacles
        if not obstacles:
            return
        self._sensor_seq += 1
        range_m = self.world.sim.sensors.obstacle_range_m
        for k, vid in enumerate(self.ids):
            found = detections(truth[k, 0], truth[k, 1], truth[k, 2], obstacles, range_m)
            stamp = to_utc_s(t_s, self.utc_epoch_us)  # UTC, as the bus's stamps are
            payload = encode_obstacles(ObstacleReport(vid, self._sensor_seq, stamp, found))
            # the vessel's own sensor: heard by its own companion, and on the direct key
            own = keys.heard(keys.radio_prefix(vid), keys.obstacles(vid))
            self._publisher(own, _OBSTACLES_ENCODING).put(payload)
            self._publisher(keys.obstacles(vid), _OBSTACLES_ENCODING).put(payload)

    def _publisher(self, key: str, encoding: zenoh.Encoding) -> zenoh.Publisher:
        """The publisher of ``key``, declared on first use: a declared key costs a third less
        a put than a key resolved each time, and nothing when nobody subscribes to it. The keys
        are the radio's (a receiver and a sender's state) and each vessel's two sensor keys."""
        pub = self._pubs.get(key)
        if pub is None:
            pub = self._pubs[key] = self.session.declare_publisher(key, encoding=encoding)
        return pub

    def stats(self) -> dict[str, object]:
        """The radio's totals, per sender and per link (ids, ``"<sender>-><receiver>"``), and
        the sensor reports each vessel's companion was sent."""
        r = self.radio
        links: dict[str, dict[str, int]] = {}
        for (tx, rx, outcome), n in sorted(r.links.items()):
            links.setdefault(f"{self.ids[tx]}->{self.ids[rx]}", {})[outcome] = n
        return {
            "offered": r.offered,
            "delivered": r.delivered,
            "out_of_range": r.out_of_range,
            "lost": r.lost,
            "not_broadcast": r.not_broadcast,
            "offered_by": {str(self.ids[k]): n for k, n in sorted(r.offered_by.items())},
            "links": links,
            "sensor_reports": self._sensor_seq if self.world.obstacles else 0,
        }

    def close(self) -> None:
        for pub in self._pubs.values():
            with contextlib.suppress(zenoh.ZError):
                pub.undeclare()
        self._subs.close()
        if self._nudger is not None:
            self._nudger.close()
        for sub in (self._states, self._diags):
            if sub is not None:
                with contextlib.suppress(zenoh.ZError):
                    sub.undeclare()
        self.session.close()
        os.close(self._wake_r)
        os.close(self._wake_w)
