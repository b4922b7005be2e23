"""From what the dashboard heard to what it shows, pure.

``Heard`` is a plain copy of the latest states, diagnostics, detections, liveliness and MAVLink
statistics; ``build_snapshot`` turns it, with the scenario's formation design, into an immutable
``FleetSnapshot``: distances between control points, radio range, funnel margins, the run's
state and speed. Diagnostics arrive as JSON from other processes: a field of the wrong type or a
non-finite number is shown as unknown, never trusted.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from usvlink.bus.codec import ObstacleReport, VesselState
from usvlink.companion.policy import LinkState
from usvlink.control.geometry import control_point
from usvlink.dashboard.model import (
    FleetSnapshot,
    MavlinkView,
    ObstacleMark,
    RunState,
    Severity,
    VesselView,
    alarms,
)
from usvlink.scenario import FollowerVessel, LeaderVessel, Scenario

#: The run's speed needs this much wall time of fleet-time history.
SPEED_MIN_WALL_S = 0.5
#: Slower than this (simulated seconds per wall second) is not moving.
MOVING_SPEED = 0.01
#: Fleet time that has not moved for this long of wall time reads STOPPED.
STOPPED_AFTER_S = 2.0
#: A hold past the control period by this factor is shown in the warning colour (a companion
#: reports the period itself unless its stream holds longer).
HOLD_OVER = 1.0 + 1e-6


@dataclass(frozen=True)
class MavHeard:
    """One vessel on the MAVLink GCS stream (wall-clock stamps)."""

    last_heartbeat_s: float | None = None
    mode: str = "?"
    armed: bool = False
    failsafe: bool = False
    rate_hz: float = 0.0
    loss_pct: float | None = None


@dataclass(frozen=True)
class Heard:
    """Everything heard so far, keyed by vessel id (``mavlink`` by sysid)."""

    now_s: float
    states: Mapping[int, VesselState]
    diag: Mapping[int, Mapping[str, Any]]
    obstacles: Mapping[int, ObstacleReport]
    alive: frozenset[int]
    mavlink: Mapping[int, MavHeard]
    state_rates_hz: Mapping[int, float]
    trail: tuple[tuple[float, float], ...] = ()  # the leader's recent positions, oldest first
    first_stamp_s: float | None = None  # the first state's stamp heard (UTC)

    @property
    def fleet_time_s(self) -> float | None:
        """The newest telemetry stamp of any vessel (UTC, as the bus's stamps are)."""
        return max((s.stamp_s for s in self.states.values()), default=None)

    @property
    def elapsed_s(self) -> float | None:
        """The fleet's time since the first state heard: the dashboard's ``t``."""
        newest, first = self.fleet_time_s, self.first_stamp_s
        if newest is None:
            return None
        return newest - (newest if first is None else first)


def run_state(
    history: Sequence[tuple[float, float]], now_s: float
) -> tuple[RunState, float | None]:
    """(state, speed factor) from (wall, fleet time) pairs, oldest first."""
    if not history:
        return RunState.WAITING, None
    speed = None
    (w0, t0), (w1, t1) = history[0], history[-1]
    if w1 - w0 > SPEED_MIN_WALL_S:
        speed = (t1 - t0) / (w1 - w0)
    recent = now_s - w1 < STOPPED_AFTER_S
    moving = speed is not None and speed > MOVING_SPEED
    return (RunState.RUNNING if recent and moving else RunState.STOPPED), speed


def _number(value: Any) -> float | None:
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    return float(value) if math.isfinite(value) else None


def _link_state(value: Any) -> LinkState:
    try:
        return LinkState(str(value))
    except ValueError:
        return LinkState.WAITING


def _funnel_margin(z: Any) -> float | None:
    """1 - max |z| over e1..e3 (negative: outside a formation funnel)."""
    if not isinstance(z, list) or len(z) < 3:
        return None
    values = [_number(x) for x in z[:3]]
    if any(x is None for x in values):
        return None
    return 1.0 - max(abs(x) for x in values if x is not None)


def _leader_geometry(
    sc: Scenario, f: FollowerVessel, heard: Heard
) -> tuple[float | None, bool | None]:
    """(control-point distance to the leader, within L) from the two states heard."""
    own, lead = heard.states.get(f.id), heard.states.get(f.leader_id)
    if own is None or lead is None:
        return None, None
    xi, yi = control_point(own.north_m, own.east_m, own.psi_rad, f.control_point_offset_m)
    zeta_j = sc.vessel(f.leader_id).control_point_offset_m
    xj, yj = control_point(lead.north_m, lead.east_m, lead.psi_rad, zeta_j)
    separation = math.hypot(lead.north_m - own.north_m, lead.east_m - own.east_m)
    return math.hypot(xj - xi, yj - yi), separation < f.comm_range_m


def _obstacle_distance(v: LeaderVessel | FollowerVessel, heard: Heard) -> float | None:
    """Surface distance from the control point to the nearest obstacle the vessel detects."""
    own, report = heard.states.get(v.id), heard.obstacles.get(v.id)
    if own is None or report is None or not report.detections:
        return None
    xb, yb = control_point(own.north_m, own.east_m, own.psi_rad, v.control_point_offset_m)
    return min(math.hypot(o.north_m - xb, o.east_m - yb) - o.radius_m for o in report.detections)


def vessel_view(sc: Scenario, v: LeaderVessel | FollowerVessel, heard: Heard) -> VesselView:
    mav = heard.mavlink.get(v.sysid, MavHeard())
    state = heard.states.get(v.id)
    d = heard.diag.get(v.id, {})
    f = v.follower
    distance, in_range = _leader_geometry(sc, f, heard) if f is not None else (None, None)
    fleet_t = heard.fleet_time_s
    outside = d.get("outside", 0)
    hold_ms = _number(d.get("command_hold_ms"))
    return VesselView(
        vessel_id=v.id,
        role=v.role,
        leader_id=f.leader_id if f is not None else None,
        mavlink=MavlinkView(
            None if mav.last_heartbeat_s is None else heard.now_s - mav.last_heartbeat_s,
            mav.rate_hz,
            mav.loss_pct,
            mav.mode,
            mav.armed,
            mav.failsafe,
        ),
        alive=v.id in heard.alive,
        state_age_s=None if state is None or fleet_t is None else fleet_t - state.stamp_s,
        state_rate_hz=heard.state_rates_hz.get(v.id, 0.0),
        link=_link_state(d.get("link")) if f is not None else LinkState.OK,
        leader_age_s=_number(d.get("leader_age_s")),
        in_radio_range=in_range,
        distance_m=distance,
        min_separation_m=f.min_separation_m if f is not None else None,
        comm_range_m=f.comm_range_m if f is not None else None,
        funnel_margin=_funnel_margin(d.get("z")),
        obstacle_distance_m=_obstacle_distance(v, heard),
        tau_u_n=_number(d.get("tau_u_n")),
        tau_r_nm=_number(d.get("tau_r_nm")),
        saturated=d.get("saturated") is True,
        loop_rate_hz=_number(d.get("telemetry_rate_hz")),
        loop_rate_short=_findings(d.get("telemetry_rate_findings")),
        param_findings=_parameters_named(d.get("autopilot_param_findings")),
        hold_ms=hold_ms,
        hold_long=hold_ms is not None and hold_ms > 1e3 / sc.controller.control_rate_hz * HOLD_OVER,
        latency_ms_p99=_number(d.get("latency_ms_p99")),
        outside=outside if isinstance(outside, int) and not isinstance(outside, bool) else 0,
        north_m=state.north_m if state is not None else None,
        east_m=state.east_m if state is not None else None,
        psi_rad=state.psi_rad if state is not None else None,
    )


def _parameters_named(value: Any) -> tuple[str, ...]:
    """The parameter each finding starts with (``usvlink.companion.autopilot_params``); only
    strings count, and at most a handful."""
    if not isinstance(value, list):
        return ()
    names = [f.split(" ", 1)[0] for f in value if isinstance(f, str) and f]
    return tuple(n[:24] for n in names[:12])


def _findings(value: Any) -> bool:
    """A companion's non-empty list of findings (anything else counts as none)."""
    return isinstance(value, list) and len(value) > 0


def obstacle_marks(heard: Heard) -> tuple[ObstacleMark, ...]:
    """Every obstacle any vessel's sensor reported, once (by id), in id order."""
    seen: dict[int, ObstacleMark] = {}
    for report in heard.obstacles.values():
        for d in report.detections:
            seen[d.obstacle_id] = ObstacleMark(d.obstacle_id, d.north_m, d.east_m, d.radius_m)
    return tuple(seen[k] for k in sorted(seen))


def build_snapshot(
    scenario: Scenario,
    heard: Heard,
    history: Sequence[tuple[float, float]],
    events: tuple[str, ...] = (),
    notes: tuple[str, ...] = (),
) -> FleetSnapshot:
    """The fleet as the dashboard shows it; ``history`` is (wall, fleet time), oldest first."""
    state, speed = run_state(history, heard.now_s)
    views = tuple(vessel_view(scenario, v, heard) for v in scenario.vessels)
    snap = FleetSnapshot(
        scenario.name, heard.elapsed_s, speed, state, views, events, 0, notes,
        heard.trail, obstacle_marks(heard),
    )  # fmt: skip
    return dataclasses.replace(
        snap, alarm_count=alarms(snap), warning_count=alarms(snap, Severity.WARNING)
    )
