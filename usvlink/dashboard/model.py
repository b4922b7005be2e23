"""What the dashboard shows, as immutable snapshots, and the events between two of them.

Pure: ``FleetSnapshot`` is built by the collector from what it heard; ``active_alarms`` judges
one snapshot (one alarm model for the header's count, the rows and the events);
``events_between`` compares two. Nothing here touches Zenoh, MAVLink or the terminal.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum
from typing import NamedTuple

from usvlink.companion.policy import LinkState
from usvlink.scenario import Role

#: An autopilot heartbeat older than this (wall seconds) is an alarm.
HEARTBEAT_STALE_S = 3.0
#: Funnel bits of e1..e3 (the formation errors) in a diagnostics ``outside`` mask.
FORMATION_BITS = 0b111


class RunState(StrEnum):
    WAITING = "WAITING"
    RUNNING = "RUNNING"
    STOPPED = "STOPPED"


@dataclass(frozen=True)
class MavlinkView:
    heartbeat_age_s: float | None = None  # wall seconds since the last autopilot heartbeat
    rate_hz: float = 0.0  # messages per second from this vessel on the GCS stream
    loss_pct: float | None = None  # from MAVLink sequence numbers
    mode: str = "?"
    armed: bool = False
    failsafe: bool = False


@dataclass(frozen=True)
class VesselView:
    vessel_id: int
    role: Role
    leader_id: int | None
    mavlink: MavlinkView = MavlinkView()
    alive: bool = False  # companion liveliness token
    state_age_s: float | None = None  # age of its last state against the newest stamp (UTC)
    state_rate_hz: float = 0.0
    link: LinkState = LinkState.WAITING  # the controller's view of its leader
    leader_age_s: float | None = None
    in_radio_range: bool | None = None
    distance_m: float | None = None  # to its leader, control points
    min_separation_m: float | None = None  # R_m
    comm_range_m: float | None = None  # L
    funnel_margin: float | None = None  # 1 - max |z| over e1..e3 (negative: outside)
    obstacle_distance_m: float | None = None
    tau_u_n: float | None = None
    tau_r_nm: float | None = None
    saturated: bool = False
    loop_rate_hz: float | None = None
    loop_rate_short: bool = False  # the companion found its telemetry slower than it asked
    #: the autopilot's parameters its companion found changing the setpoints (their names)
    param_findings: tuple[str, ...] = ()
    hold_ms: float | None = None  # how long its authority limit assumes a command is held
    hold_long: bool = False  # longer than the control period: an uneven or slow stream
    latency_ms_p99: float | None = None
    outside: int = 0  # funnel bits of the last diagnostics
    north_m: float | None = None  # where its last state put it (fleet frame)
    east_m: float | None = None
    psi_rad: float | None = None


class ObstacleMark(NamedTuple):
    """An obstacle as the vessels' sensors reported it."""

    obstacle_id: int
    north_m: float
    east_m: float
    radius_m: float


@dataclass(frozen=True)
class FleetSnapshot:
    scenario: str
    sim_time_s: float | None  # seconds since the first state heard (``Heard.elapsed_s``)
    speed_factor: float | None
    run_state: RunState
    vessels: tuple[VesselView, ...]
    events: tuple[str, ...] = ()
    alarm_count: int = 0
    notes: tuple[str, ...] = field(default=())
    trail: tuple[tuple[float, float], ...] = ()  # the leader's recent (north, east), oldest first
    obstacles: tuple[ObstacleMark, ...] = ()
    alarm_since_s: float | None = None  # when the longest-standing active alarm was raised
    warning_count: int = 0


def distance_alarm(v: VesselView) -> bool:
    """Distance to the leader at or beyond a bound (the paper's R_m < l < L)."""
    if v.distance_m is None or v.min_separation_m is None or v.comm_range_m is None:
        return False
    return not v.min_separation_m < v.distance_m < v.comm_range_m


#: A follower this close to R_m or L, or with a funnel margin below ``FUNNEL_WARN``, is near
#: a bound: a warning, and its link is drawn in the warning colour.
DISTANCE_WARN_M = 0.5
FUNNEL_WARN = 0.1


def distance_margin_m(v: VesselView) -> float | None:
    """How far the distance to the leader is from the nearer of R_m and L (negative: beyond)."""
    if v.distance_m is None or v.min_separation_m is None or v.comm_range_m is None:
        return None
    return min(v.distance_m - v.min_separation_m, v.comm_range_m - v.distance_m)


def near_bound(v: VesselView) -> bool:
    """Inside every bound, but within the warning margins of a distance bound or a funnel."""
    if distance_alarm(v) or funnel_alarm(v):
        return False
    margin = distance_margin_m(v)
    near_distance = margin is not None and margin < DISTANCE_WARN_M
    return near_distance or (v.funnel_margin is not None and v.funnel_margin < FUNNEL_WARN)


def obstacle_alarm(v: VesselView) -> bool:
    return (
        v.obstacle_distance_m is not None
        and v.min_separation_m is not None
        and v.obstacle_distance_m <= v.min_separation_m
    )


def funnel_alarm(v: VesselView) -> bool:
    """Outside a formation funnel (e1..e3): by the last diagnostics' bits or its margin."""
    left = v.funnel_margin is not None and v.funnel_margin <= 0.0
    return bool(v.outside & FORMATION_BITS) or left


class Severity(StrEnum):
    WARNING = "warning"
    ALARM = "alarm"


@dataclass(frozen=True)
class Alarm:
    """One condition that needs the operator: which vessel, what, how bad, in words when it is
    raised and when it clears."""

    vessel_id: int
    kind: str  # distance, obstacle, funnel, link, heartbeat, failsafe, companion, params
    severity: Severity
    raised: str
    cleared: str


def active_alarms(snap: FleetSnapshot) -> tuple[Alarm, ...]:
    """Every alarm the snapshot shows: a bound crossed (distance, obstacle), a formation funnel
    left, the link to the leader lost, an autopilot silent or in failsafe, a companion gone
    while the fleet runs; and, at warning severity, a follower near a bound or an autopilot
    whose parameters its companion found changing the setpoints."""
    out: list[Alarm] = []
    a = Severity.ALARM
    for v in snap.vessels:
        i = v.vessel_id
        if near_bound(v):
            text = "near a bound"
            out.append(Alarm(i, "near", Severity.WARNING, text, "clear of the bounds"))
        if distance_alarm(v):
            text = f"distance {v.distance_m:.2f} m outside (R_m, L)"
            out.append(Alarm(i, "distance", a, text, "distance back inside (R_m, L)"))
        if obstacle_alarm(v):
            out.append(Alarm(i, "obstacle", a, "within R_m of an obstacle", "clear of obstacles"))
        if funnel_alarm(v):
            out.append(Alarm(i, "funnel", a, "left a formation funnel", "back in the funnels"))
        if v.link == LinkState.LOST:
            out.append(Alarm(i, "link", a, "link to leader lost", "link to leader regained"))
        age = v.mavlink.heartbeat_age_s
        if age is None or age > HEARTBEAT_STALE_S:
            out.append(
                Alarm(i, "heartbeat", a, "no autopilot heartbeat", "autopilot heartbeat back")
            )
        if v.mavlink.failsafe:
            out.append(Alarm(i, "failsafe", a, "FAILSAFE", "failsafe cleared"))
        if v.param_findings:
            text = "autopilot parameters change its setpoints: " + ", ".join(v.param_findings)
            out.append(Alarm(i, "params", Severity.WARNING, text, "autopilot parameters right"))
        if not v.alive and snap.run_state == RunState.RUNNING:
            out.append(Alarm(i, "companion", a, "companion GONE", "companion back"))
    return tuple(out)


def alarms(snap: FleetSnapshot, severity: Severity = Severity.ALARM) -> int:
    """How many alarms of ``severity`` are active: what the header counts."""
    return sum(a.severity == severity for a in active_alarms(snap))


def events_between(old: FleetSnapshot | None, new: FleetSnapshot) -> list[str]:
    """Mode and arming changes and companions gone or back (``AlarmLog`` says the alarms)."""
    if old is None:
        return []
    t = f"{new.sim_time_s:7.2f}s" if new.sim_time_s is not None else "   --  "
    before = {v.vessel_id: v for v in old.vessels}
    out = []
    for v in new.vessels:
        p = before.get(v.vessel_id)
        if p is None:
            continue
        name = f"vessel {v.vessel_id}"
        if v.mavlink.mode != p.mavlink.mode and p.mavlink.mode != "?":
            out.append(f"{t} {name}: mode {p.mavlink.mode} -> {v.mavlink.mode}")
        if v.mavlink.armed != p.mavlink.armed:
            out.append(f"{t} {name}: {'armed' if v.mavlink.armed else 'disarmed'}")
        if p.alive != v.alive:
            out.append(f"{t} {name}: {'companion back' if v.alive else 'companion GONE'}")
    return out


#: An alarm clears only once its condition has been gone this long (seconds of fleet time), so
#: a vessel riding a funnel's edge does not flap raised-cleared-raised every refresh.
CLEAR_AFTER_S = 1.0
AlarmKey = tuple[int, str]


@dataclass
class AlarmLog:
    """Alarms over time: raised at once, cleared after ``CLEAR_AFTER_S`` without the condition,
    each with the fleet time it was raised at (its "since")."""

    active: dict[AlarmKey, tuple[Alarm, float]] = field(default_factory=dict)
    _gone_since: dict[AlarmKey, float] = field(default_factory=dict)

    def update(self, snap: FleetSnapshot, now_s: float) -> list[str]:
        """Take the snapshot's alarms at ``now_s``; the events of alarms raised and cleared."""
        t = f"{now_s:7.2f}s"
        out: list[str] = []
        now = {(a.vessel_id, a.kind): a for a in active_alarms(snap)}
        for key, alarm in now.items():
            self._gone_since.pop(key, None)
            if key not in self.active:
                self.active[key] = (alarm, now_s)
                if alarm.kind != "companion":  # said by events_between
                    out.append(f"{t} vessel {alarm.vessel_id}: {alarm.raised}")
            else:
                self.active[key] = (alarm, self.active[key][1])  # newest words, same since
        for key in [k for k in self.active if k not in now]:
            gone = self._gone_since.setdefault(key, now_s)
            if now_s - gone >= CLEAR_AFTER_S:
                alarm, _ = self.active.pop(key)
                del self._gone_since[key]
                if alarm.kind not in ("companion", "heartbeat"):
                    out.append(f"{t} vessel {alarm.vessel_id}: {alarm.cleared}")
        return out

    def count(self, severity: Severity = Severity.ALARM) -> int:
        return sum(a.severity == severity for a, _ in self.active.values())

    def oldest_since(self) -> float | None:
        """The fleet time the longest-standing active alarm (not warning) was raised at."""
        return min(
            (since for a, since in self.active.values() if a.severity == Severity.ALARM),
            default=None,
        )
