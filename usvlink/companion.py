"""``usvlink control``: the companion computer of one vessel.

Telemetry in over MAVLink (ODOMETRY at the control rate: pose and body velocities on the
autopilot's clock), neighbour state and obstacle detections in over Zenoh, the paper's controller
on every fresh telemetry sample, MANUAL_CONTROL setpoints out. The global leader's companion only
publishes its state; its autopilot runs the path in AUTO.

Stale data is never used silently: leader state older than ``leader_max_age_s`` (on the telemetry
clock) is LINK_LOST; the last command is held for ``hold_last_s``, then zero thrust is commanded
until fresh state returns. Payloads that do not decode are counted and dropped.
"""

from __future__ import annotations

import logging
import math
import selectors
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import zenoh

from usvlink.bus import keys
from usvlink.bus.codec import (
    ObstacleReport,
    PayloadError,
    VesselState,
    decode_obstacles,
    decode_state,
    encode_diag,
    encode_state,
)
from usvlink.control.build import follower_params
from usvlink.control.formation import (
    ControlOutput,
    VesselPose,
    follower_step,
    initial_state,
    no_obstacles,
)
from usvlink.geodesy import Datum, geodetic_to_ned, ned_to_geodetic
from usvlink.mavlink.codec import MAV, RoverMode, from_deg_e7, latency_tag, quaternion_yaw
from usvlink.mavlink.link import AutopilotLink
from usvlink.scenario import ROLE_LEADER, Scenario

log = logging.getLogger(__name__)

LINK_WAITING = "WAITING"
LINK_OK = "OK"
LINK_LOST = "LINK_LOST"


@dataclass
class Latest:
    """Latest-value-wins slot filled from a Zenoh thread."""

    value: Any = None
    received: int = 0
    bad: int = 0
    lock: threading.Lock = field(default_factory=threading.Lock)

    def offer(self, value: Any, stamp: float) -> None:
        with self.lock:
            self.received += 1
            if self.value is None or stamp >= self.value.stamp_s:
                self.value = value

    def reject(self) -> None:
        with self.lock:
            self.bad += 1

    def get(self) -> Any:
        with self.lock:
            return self.value


class Companion:
    def __init__(
        self,
        scenario: Scenario,
        vessel_id: int,
        link: AutopilotLink,
        session: zenoh.Session,
        prefix: str,
    ) -> None:
        self.scenario = scenario
        self.vessel = scenario.vessel(vessel_id)
        self.link = link
        self.session = session
        self.prefix = prefix
        self.cc = scenario.companion
        self.is_leader = self.vessel.role == ROLE_LEADER
        self.params = None if self.vessel.follower is None else follower_params(scenario, vessel_id)
        self.state = initial_state()
        self.leader = Latest()
        self.obstacles = Latest()
        self.seq = 0
        self.origin_offset: tuple[float, float] | None = None
        self.last_sample_s: float | None = None
        self.last_command: tuple[float, float] = (0.0, 0.0)
        self.last_command_s: float | None = None
        self.link_status = LINK_WAITING
        self.output: ControlOutput | None = None
        self.samples = 0
        self._rate_window: list[float] = []
        self._next_diag_s = 0.0
        self._next_beat = 0.0
        self._next_setup = 0.0
        self._latency_ms: list[float] = []
        self.started = False
        self.pub_state = session.declare_publisher(keys.state(vessel_id))
        self.pub_diag = session.declare_publisher(keys.diag(vessel_id))
        self.token = session.liveliness().declare_token(keys.alive(vessel_id))
        self.subs = []
        if self.vessel.follower is not None:
            leader_key = keys.heard(prefix, keys.state(self.vessel.follower.leader_id))
            own_obstacles = keys.heard(prefix, keys.obstacles(vessel_id))
            self.subs.append(session.declare_subscriber(leader_key, self._on_leader))
            self.subs.append(session.declare_subscriber(own_obstacles, self._on_obstacles))

    # ---- Zenoh threads: decode, count, keep the latest -----------------------------------
    def _on_leader(self, sample: zenoh.Sample) -> None:
        try:
            state = decode_state(sample.payload.to_bytes())
        except PayloadError:
            self.leader.reject()
            return
        assert self.vessel.follower is not None
        if state.vessel_id != self.vessel.follower.leader_id:
            self.leader.reject()
            return
        self.leader.offer(state, state.stamp_s)

    def _on_obstacles(self, sample: zenoh.Sample) -> None:
        try:
            report = decode_obstacles(sample.payload.to_bytes())
        except PayloadError:
            self.obstacles.reject()
            return
        self.obstacles.offer(report, report.stamp_s)

    # ---- MAVLink ----------------------------------------------------------------------------
    def _setup(self, now: float) -> None:
        """Ask for what we need until we have it; arm and set the mode once the run starts."""
        if now < self._next_setup:
            return
        self._next_setup = now + 0.2
        if self.origin_offset is None:
            self.link.request_message(MAV.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN)
        if self.last_sample_s is None or self._sample_rate_hz() < 0.5 * self._want_rate_hz():
            self.link.request_rate(MAV.MAVLINK_MSG_ID_ODOMETRY, self._want_rate_hz())
        if self.started and not self._engaged():
            # both at once: the autopilot takes them in order
            if not self.link.armed:
                self.link.arm(True)
            self.link.set_mode(self._wanted_mode())

    def _wanted_mode(self) -> RoverMode:
        return RoverMode.AUTO if self.is_leader else RoverMode.MANUAL

    def _engaged(self) -> bool:
        return self.link.armed and self.link.mode == int(self._wanted_mode())

    def _want_rate_hz(self) -> float:
        return self.scenario.simulation.control_rate_hz

    def _sample_rate_hz(self) -> float:
        w = self._rate_window
        if len(w) < 2 or w[-1] <= w[0]:
            return 0.0
        return (len(w) - 1) / (w[-1] - w[0])

    def _on_origin(self, msg: Any) -> None:
        datum = self.scenario.datum
        origin = Datum(from_deg_e7(msg.latitude), from_deg_e7(msg.longitude), msg.altitude / 1e3)
        self.origin_offset = geodetic_to_ned(origin.lat_deg, origin.lon_deg, datum)

    def _on_odometry(self, msg: Any, wall_s: float) -> None:
        if self.origin_offset is None or msg.frame_id != MAV.MAV_FRAME_LOCAL_NED:
            return
        t = msg.time_usec * 1e-6
        if self.last_sample_s is not None and t <= self.last_sample_s:
            return  # duplicate or reordered
        self.last_sample_s = t
        self._rate_window.append(t)
        if len(self._rate_window) > 200:
            del self._rate_window[0]
        north = msg.x + self.origin_offset[0]
        east = msg.y + self.origin_offset[1]
        psi = quaternion_yaw(msg.q)
        own = VesselPose(north, east, psi, msg.vx, msg.vy, msg.yawspeed)
        lat, lon = ned_to_geodetic(north, east, self.scenario.datum)
        self.seq += 1
        self.pub_state.put(
            encode_state(
                VesselState(
                    self.vessel.id,
                    self.seq,
                    t,
                    north,
                    east,
                    lat,
                    lon,
                    psi,
                    msg.vx,
                    msg.vy,
                    msg.yawspeed,
                )
            )
        )
        if not self.started and t >= self.cc.start_s:
            self.started = True
            self._next_setup = 0.0
            self._setup(time.monotonic())
            log.info("vessel %d: run starts at t = %.3f s", self.vessel.id, t)
        if self.started and self.params is not None and self._engaged():
            self._control(own, t, msg)
            self._latency_ms.append((time.monotonic() - wall_s) * 1e3)
            if len(self._latency_ms) > 2000:
                del self._latency_ms[:1000]
        if t >= self._next_diag_s:
            self._next_diag_s = t + 1.0 / self.cc.diag_rate_hz
            self._publish_diag(t)

    def _control(self, own: VesselPose, t: float, msg: Any) -> None:
        assert self.params is not None
        leader: VesselState | None = self.leader.get()
        fresh = leader is not None and t - leader.stamp_s <= self.cc.leader_max_age_s
        if fresh:
            assert leader is not None
            self.link_status = LINK_OK
            report: ObstacleReport | None = self.obstacles.get()
            table = no_obstacles()
            if report is not None and t - report.stamp_s <= self.cc.obstacle_max_age_s:
                table = np.array([(d.north_m, d.east_m, d.radius_m) for d in report.detections])
                table = table.reshape(-1, 3)
            lead = VesselPose(
                leader.north_m,
                leader.east_m,
                leader.psi_rad,
                leader.u_mps,
                leader.v_mps,
                leader.r_radps,
            )
            self.state, self.output = follower_step(self.params, self.state, own, lead, table, t)
            tau_u = self.output.surge_force_n
            tau_r = self.output.yaw_moment_nm
            throttle = tau_u / self.vessel.max_surge_force_n
            steering = tau_r / self.vessel.max_yaw_moment_nm
            self.last_command = (throttle, steering)
            self.last_command_s = t
        else:
            if self.link_status != LINK_LOST and leader is not None:
                log.warning(
                    "vessel %d: leader state is %.2f s old: LINK_LOST",
                    self.vessel.id,
                    t - leader.stamp_s,
                )
            self.link_status = LINK_LOST if leader is not None else LINK_WAITING
            holding = (
                self.last_command_s is not None and t - self.last_command_s <= self.cc.hold_last_s
            )
            throttle, steering = self.last_command if holding else (0.0, 0.0)
        self.samples += 1
        self.link.manual_control(throttle, steering, latency_tag(t))

    def _publish_diag(self, t: float) -> None:
        out = self.output
        leader = self.leader.get()
        report = self.obstacles.get()
        lat = sorted(self._latency_ms[-400:])
        diag: dict[str, Any] = {
            "vessel": self.vessel.id,
            "t_s": t,
            "role": self.vessel.role,
            "started": self.started,
            "link": self.link_status,
            "autopilot": {
                "mode": self.link.mode,
                "armed": self.link.armed,
                "failsafe": self.link.failsafe,
            },
            "telemetry_rate_hz": self._sample_rate_hz(),
            "leader_age_s": None if leader is None else t - leader.stamp_s,
            "obstacle_age_s": None if report is None else t - report.stamp_s,
            "bad_payloads": self.leader.bad + self.obstacles.bad,
            "leader_messages": self.leader.received,
            "samples": self.samples,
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
        sel = selectors.DefaultSelector()
        fd = self.link.fileno()
        if fd >= 0:
            sel.register(fd, selectors.EVENT_READ)
        try:
            while not should_stop():
                now = time.monotonic()
                if now >= self._next_beat:
                    self._next_beat = now + 1.0
                    self.link.heartbeat()
                self._setup(now)
                for msg in self.link.poll():
                    kind = msg.get_type()
                    if kind == "ODOMETRY":
                        self._on_odometry(msg, now)
                    elif kind == "GPS_GLOBAL_ORIGIN":
                        self._on_origin(msg)
                if fd >= 0:
                    sel.select(0.05)
                else:
                    time.sleep(0.001)
        finally:
            sel.close()

    def shutdown(self) -> None:
        """Leave the vessel safe: zero thrust, HOLD, disarmed."""
        for _ in range(3):
            self.link.manual_control(0.0, 0.0)
            self.link.set_mode(RoverMode.HOLD)
            self.link.arm(False)
        for s in self.subs:
            s.undeclare()
        self.token.undeclare()


def _finite_or_none(x: float) -> float | None:
    return x if math.isfinite(x) else None
