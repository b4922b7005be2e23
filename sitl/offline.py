"""Offline run: dynamics and every follower's controller in one process, no networking.

The controller samples at ``control_rate_hz`` with a zero-order hold on its commands; the
physics integrates with RK4 at ``physics_rate_hz`` in between. The loop is one compiled kernel
(numba, when installed) run in chunks so that a progress bar can follow it.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from sitl.dynamics.disturbance import random_walk_table
from sitl.dynamics.fleet import advance, sync_scheduled_velocities
from sitl.dynamics.leader import SCHEDULE_COLUMNS
from sitl.dynamics.vessel import KIND_HULL, KIND_SCHEDULE, FleetModel, hull_table, mass_table
from sitl.summary import control_points, obstacle_distances, summarise
from usvlink._jit import HAVE_NUMBA, kernel
from usvlink.control.build import follower_params, obstacle_table
from usvlink.control.formation import (
    DIAGNOSTIC_COLUMNS,
    ControllerState,
    FollowerParams,
    VesselPose,
    follower_step,
    initial_state,
    write_output_row,
)
from usvlink.hull import mass_terms
from usvlink.numeric import clip_symmetric
from usvlink.rundir import timeseries_path, write_scenario, write_summary, write_timeseries
from usvlink.scenario import ROLE_LEADER, Scenario

log = logging.getLogger(__name__)

WALK_DT_S = 0.1


def build_fleet_model(scenario: Scenario) -> FleetModel:
    """The physics model of the scenario's fleet (commands zero)."""
    n = len(scenario.vessels)
    kinds = np.array(
        [KIND_SCHEDULE if v.role == ROLE_LEADER else KIND_HULL for v in scenario.vessels],
        dtype=np.int64,
    )
    schedule = np.zeros((max(len(scenario.leader_path), 1), SCHEDULE_COLUMNS))
    for k, seg in enumerate(scenario.leader_path):
        schedule[k] = (
            seg.t_start_s,
            seg.surge_mps,
            seg.sway_mps,
            seg.yaw_rate_radps,
            seg.yaw_rate_amplitude_radps,
            seg.yaw_rate_omega_radps,
        )
    const = np.array([v.disturbance.constant for v in scenario.vessels], dtype=float)
    amp = np.array([v.disturbance.amplitude for v in scenario.vessels], dtype=float)
    period = np.array([v.disturbance.period_s for v in scenario.vessels], dtype=float)
    omega = np.where(period > 0.0, 2.0 * np.pi / np.where(period > 0.0, period, 1.0), 0.0)
    phase = np.array([v.disturbance.phase_rad for v in scenario.vessels], dtype=float)
    sigma = np.array([v.disturbance.walk_sigma for v in scenario.vessels], dtype=float)
    bound = np.array([v.disturbance.walk_bound for v in scenario.vessels], dtype=float)
    if np.any(sigma > 0.0):
        seed = sum(v.disturbance.seed * 1000003**k for k, v in enumerate(scenario.vessels))
        walk = random_walk_table(sigma, bound, scenario.duration_s, WALK_DT_S, seed % 2**63)
    else:
        walk = np.zeros((n, 1, 3))
    return FleetModel(
        kinds=kinds,
        hulls=hull_table([v.hull for v in scenario.vessels]),
        masses=mass_table([mass_terms(v.hull) for v in scenario.vessels]),
        commands=np.zeros((n, 2)),
        schedule=schedule,
        schedule_start_s=np.zeros(n),
        disturbance_constant=const,
        disturbance_amplitude=amp,
        disturbance_omega_radps=omega,
        disturbance_phase_rad=phase,
        walk=walk,
        walk_dt_s=WALK_DT_S,
    )


def initial_fleet_state(scenario: Scenario, model: FleetModel) -> npt.NDArray[np.float64]:
    x = np.array(
        [
            (p.x_m, p.y_m, p.psi_rad, p.u_mps, p.v_mps, p.r_radps)
            for p in (v.initial for v in scenario.vessels)
        ],
        dtype=float,
    )
    sync_scheduled_velocities(0.0, x, model)
    return x


@dataclass
class OfflineRecord:
    """What an offline run records, at every log sample."""

    t_s: npt.NDArray[np.float64]  # (m,)
    truth: npt.NDArray[np.float64]  # (m, n, 6): x, y, psi, u, v, r
    applied: npt.NDArray[np.float64]  # (m, n, 2): saturated tau_u, tau_r held from this sample
    saturated: npt.NDArray[np.float64]  # (m, n): 1 where a command was clipped
    diagnostics: npt.NDArray[np.float64]  # (m, n_followers, len(DIAGNOSTIC_COLUMNS))
    follower_rows: npt.NDArray[np.int64]  # fleet row of each follower
    leader_rows: npt.NDArray[np.int64]  # fleet row of each follower's leader
    final_states: list[ControllerState]
    wall_time_s: float


@kernel
def _closed_loop(
    x: npt.NDArray[np.float64],
    model: FleetModel,
    params: tuple[FollowerParams, ...],
    states: list[ControllerState],
    follower_rows: npt.NDArray[np.int64],
    leader_rows: npt.NDArray[np.int64],
    obstacles: npt.NDArray[np.float64],
    limits: npt.NDArray[np.float64],
    dt_control_s: float,
    substeps: int,
    log_every: int,
    k_begin: int,
    k_end: int,
    k_last: int,
    t_log: npt.NDArray[np.float64],
    truth: npt.NDArray[np.float64],
    applied: npt.NDArray[np.float64],
    saturated: npt.NDArray[np.float64],
    diag: npt.NDArray[np.float64],
) -> npt.NDArray[np.float64]:
    dt_physics = dt_control_s / substeps
    for k in range(k_begin, k_end):
        t = k * dt_control_s
        for f in range(follower_rows.shape[0]):
            i = follower_rows[f]
            j = leader_rows[f]
            own = VesselPose(x[i, 0], x[i, 1], x[i, 2], x[i, 3], x[i, 4], x[i, 5])
            lead = VesselPose(x[j, 0], x[j, 1], x[j, 2], x[j, 3], x[j, 4], x[j, 5])
            new_state, out = follower_step(params[f], states[f], own, lead, obstacles, t)
            states[f] = new_state
            model.commands[i, 0] = clip_symmetric(out.surge_force_n, limits[i, 0])
            model.commands[i, 1] = clip_symmetric(out.yaw_moment_nm, limits[i, 1])
            if k % log_every == 0:
                write_output_row(out, diag[k // log_every, f])
        if k % log_every == 0:
            row = k // log_every
            t_log[row] = t
            for i in range(x.shape[0]):
                for c in range(6):
                    truth[row, i, c] = x[i, c]
                applied[row, i, 0] = model.commands[i, 0]
                applied[row, i, 1] = model.commands[i, 1]
                sat = 0.0
                if (
                    abs(model.commands[i, 0]) >= limits[i, 0]
                    or abs(model.commands[i, 1]) >= limits[i, 1]
                ):
                    sat = 1.0
                saturated[row, i] = sat
        if k < k_last:
            x = advance(t, x, dt_physics, substeps, model)
    return x


ProgressCallback = Callable[[float, float], None]


def run_closed_loop(
    scenario: Scenario,
    progress: ProgressCallback | None = None,
    chunk_s: float = 5.0,
) -> OfflineRecord:
    """Simulate the scenario's whole duration; ``progress(t_sim, duration)`` after each chunk."""
    sim = scenario.simulation
    dt_c = 1.0 / sim.control_rate_hz
    substeps = round(sim.physics_rate_hz / sim.control_rate_hz)
    log_every = round(sim.control_rate_hz / sim.log_rate_hz)
    k_last = round(scenario.duration_s * sim.control_rate_hz)
    n_log = k_last // log_every + 1

    model = build_fleet_model(scenario)
    x = initial_fleet_state(scenario, model)
    followers = scenario.followers
    follower_rows = np.array([scenario.index_of(v.id) for v in followers], dtype=np.int64)
    leader_rows = np.array(
        [scenario.index_of(v.follower.leader_id) for v in followers if v.follower], dtype=np.int64
    )
    params = tuple(follower_params(scenario, v.id) for v in followers)
    states: list[ControllerState]
    if HAVE_NUMBA:
        from numba.typed import List

        states = List([initial_state() for _ in followers])
    else:
        states = [initial_state() for _ in followers]
    limits = np.array([(v.max_surge_force_n, v.max_yaw_moment_nm) for v in scenario.vessels])
    obstacles = obstacle_table(scenario)
    n = len(scenario.vessels)
    t_log = np.zeros(n_log)
    truth = np.zeros((n_log, n, 6))
    applied = np.zeros((n_log, n, 2))
    saturated = np.zeros((n_log, n))
    diag = np.zeros((n_log, len(followers), len(DIAGNOSTIC_COLUMNS)))

    chunk = max(1, round(chunk_s * sim.control_rate_hz))
    start = time.perf_counter()
    k = 0
    while k <= k_last:
        k_end = min(k + chunk, k_last + 1)
        x = _closed_loop(
            x,
            model,
            params,
            states,
            follower_rows,
            leader_rows,
            obstacles,
            limits,
            dt_c,
            substeps,
            log_every,
            k,
            k_end,
            k_last,
            t_log,
            truth,
            applied,
            saturated,
            diag,
        )
        k = k_end
        if progress is not None:
            progress(min(k, k_last) * dt_c, scenario.duration_s)
    wall = time.perf_counter() - start
    return OfflineRecord(
        t_s=t_log,
        truth=truth,
        applied=applied,
        saturated=saturated,
        diagnostics=diag,
        follower_rows=follower_rows,
        leader_rows=leader_rows,
        final_states=list(states),
        wall_time_s=wall,
    )


BASE_COLUMNS = [
    "t_s",
    "x_m",
    "y_m",
    "psi_rad",
    "u_mps",
    "v_mps",
    "r_radps",
    "xbar_m",
    "ybar_m",
    "tau_u_n",
    "tau_r_nm",
    "saturated",
    "l_ob_true_m",
]
PAIR_COLUMNS = ["l_true_m", "theta_true_rad"]
FOLLOWER_COLUMNS = [*PAIR_COLUMNS, *DIAGNOSTIC_COLUMNS]


def outside_masks(scenario: Scenario, record: OfflineRecord) -> dict[int, npt.NDArray[np.int64]]:
    col = DIAGNOSTIC_COLUMNS.index("outside_mask")
    return {
        v.id: record.diagnostics[:, f, col].astype(np.int64)
        for f, v in enumerate(scenario.followers)
    }


def write_run_directory(
    scenario: Scenario, record: OfflineRecord, out_dir: Path, extra: dict[str, object]
) -> dict[str, object]:
    """Write scenario, per-vessel time series and summary; return the summary."""
    out_dir.mkdir(parents=True, exist_ok=True)
    write_scenario(out_dir, scenario)
    xb, yb = control_points(scenario, record.truth)
    obs = obstacle_distances(scenario, xb, yb)
    nearest = obs.min(axis=2) if obs.shape[2] else np.full(xb.shape, np.nan)
    follower_index = {v.id: f for f, v in enumerate(scenario.followers)}
    for i, vessel in enumerate(scenario.vessels):
        cols = [
            record.t_s,
            *(record.truth[:, i, c] for c in range(6)),
            xb[:, i],
            yb[:, i],
            record.applied[:, i, 0],
            record.applied[:, i, 1],
            record.saturated[:, i],
            nearest[:, i],
        ]
        names = list(BASE_COLUMNS)
        if vessel.follower is not None:
            j = scenario.index_of(vessel.follower.leader_id)
            f = follower_index[vessel.id]
            cols.append(np.hypot(xb[:, j] - xb[:, i], yb[:, j] - yb[:, i]))
            cols.append(np.arctan2(yb[:, j] - yb[:, i], xb[:, j] - xb[:, i]))
            cols.extend(record.diagnostics[:, f, c] for c in range(len(DIAGNOSTIC_COLUMNS)))
            names.extend(FOLLOWER_COLUMNS)
        write_timeseries(timeseries_path(out_dir, vessel.id), names, np.column_stack(cols))
    summary = summarise(
        scenario, "offline", record.t_s, record.truth, outside_masks(scenario, record), extra
    )
    write_summary(out_dir, summary)
    return summary


def run_offline(
    scenario: Scenario, out_dir: Path, progress: ProgressCallback | None = None
) -> dict[str, object]:
    """Run the scenario offline and write its run directory; returns the summary."""
    record = run_closed_loop(scenario, progress)
    saturation = {
        str(v.id): float(record.saturated[:, i].mean()) for i, v in enumerate(scenario.vessels)
    }
    extra: dict[str, object] = {
        "wall_time_s": record.wall_time_s,
        "jit": HAVE_NUMBA,
        "hulls": {str(v.id): v.hull_preset for v in scenario.vessels},
        "saturated_fraction": saturation,
        "avoid_radius_m": {
            str(v.id): follower_params(scenario, v.id).avoid_radius_m for v in scenario.followers
        },
    }
    log.info("closed loop of %.1f s simulated in %.2f s", scenario.duration_s, record.wall_time_s)
    return write_run_directory(scenario, record, out_dir, extra)
