"""Offline run: dynamics and every follower's controller in one process, no networking.

The controller samples at ``control_rate_hz`` with a zero-order hold on its commands; the
physics integrates with RK4 at ``physics_rate_hz`` in between. The loop is one compiled kernel
(numba, when installed) run in chunks so that a progress bar can follow it.

The leader's state a follower uses comes over the scenario's radio (``[sim.radio]``: broadcast
rate, latency and jitter, Bernoulli or bursty loss; ``sitl.comms``, the same draws as the
networked radio), at least ``[sim.offline] leader_age_s`` old (the sender's companion and the
relay), brought to the sample time over its age when ``[companion] predict_leader``, and refused
beyond ``[companion] leader_max_age_s`` (the last command held ``hold_last_s``, then zero), as
the companion does. A command takes effect ``[sim.offline] actuation_delay_s`` after its sample
(whole physics steps), plus a delay drawn per follower and sample from
``actuation_delay_weights``, the previous one held until then, and from there, read as Rover
reads it (``[sim.autopilot] rc_input``), at the autopilots' next 50 Hz read of their RC input
(``sitl.autopilot.rcin``; ``rc_read_offset_s`` places the reads). ``quantise_commands`` sends the
commands as the companion does (MANUAL_CONTROL axes) and has them read as Rover reads its RC
channels (whole-percent throttle, centidegree steering, the dead zone),
``float32_telemetry`` gives the controllers what ODOMETRY carries (float32 states, the yaw from
its float32 quaternion, whole-microsecond stamps on the autopilot's clock), and ``engage_s``
starts the followers' control that long after the start, as a networked companion's arming
and mode change do. The samples are those the autopilots' main loop sends ODOMETRY on
(``SCHED_LOOP_RATE``; every control sample at the fleet's 400 Hz), on a grid of physics steps
when its ticks fall between control samples (``World.offline_grid_hz``), and each follower's
authority limit assumes the hold its companion judges from them (``held_params``). All off by
default but Rover's read, which ``[sim.autopilot] rc_input = "on_arrival"`` turns off too, as
the paper's files do: the paper's ideal loop. With the networked run's timing (``bench/fidelity.py
--lockstep``) the offline loop is the networked one to the bit; a paced run's own timing
(``sitl.replay``, ``sitl offline --timing-from``) it replays on the physics steps.
"""

from __future__ import annotations

import functools
import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from sitl.autopilot.channels import rover_applied
from sitl.autopilot.params import ParameterTable
from sitl.autopilot.rcin import read_radio_period_s, read_radio_step
from sitl.autopilot.streams import LoopClock, autopilot_loop, loop_pattern
from sitl.autopilot.telemetry import micros
from sitl.clock import SAME_INSTANT_S
from sitl.comms import newest_delivered
from sitl.dynamics.fleet import advance
from sitl.dynamics.vessel import KIND_HULL, KIND_SCHEDULE, FleetModel
from sitl.model import build_fleet_model, initial_fleet_state
from sitl.recorder import Recorder
from sitl.scenario import World
from sitl.summary import WALL_CLOCK, summarise
from usvlink._jit import HAVE_NUMBA, jitable, kernel
from usvlink.control.build import follower_params
from usvlink.control.conditions import check_funnel_conditions
from usvlink.control.formation import (
    DIAGNOSTIC_COLUMNS,
    ControllerState,
    FollowerParams,
    VesselPose,
    follower_step,
    initial_state,
    write_output_row,
)
from usvlink.control.prediction import (
    OWN_ACTING_KEPT,
    OWN_AHEAD_SAMPLES,
    predict_own_over,
    predict_pose,
)
from usvlink.control.sampling import HOLD_JUDGED_FROM, StampWindow
from usvlink.errors import ScenarioError
from usvlink.mavlink.ardupilot import skid_steering
from usvlink.numeric import clip_symmetric
from usvlink.rundir import create_run_directory, write_obstacles, write_scenario, write_summary

if TYPE_CHECKING:
    from sitl.replay import NetworkedTiming

log = logging.getLogger(__name__)

#: ``leader_index`` at a sample the follower's companion did not take (``sitl.replay``)
NOT_SAMPLED = -2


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
    leader_index: npt.NDArray[np.int64]  # (n_followers, samples): leader_schedule
    actuation_delays: npt.NDArray[np.int64]  # (n_followers, samples or 0): actuation_delays
    sampled: npt.NDArray[np.bool_]  # (samples,): telemetry_samples
    physics_rate_hz: float
    grid_hz: float  # the samples' grid (``World.offline_grid_hz``; a replay's physics steps)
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
    history: npt.NDArray[np.float64],
    leader_index: npt.NDArray[np.int64],
    max_age_samples: int,
    hold_samples: int,
    last_good: npt.NDArray[np.int64],
    predict: bool,
    ahead_own: bool,
    ahead_max_s: float,
    ahead_given: npt.NDArray[np.float64],
    acting: npt.NDArray[np.float64],
    acting_n: npt.NDArray[np.int64],
    sent: npt.NDArray[np.float64],
    delays: npt.NDArray[np.int64],
    pending: npt.NDArray[np.float64],
    queue: npt.NDArray[np.float64],
    queue_at: npt.NDArray[np.int64],
    heads: npt.NDArray[np.int64],
    tails: npt.NDArray[np.int64],
    channels: npt.NDArray[np.int64],
    float32: bool,
    engage_k: int,
    clock0_s: float,
    sampled: npt.NDArray[np.bool_],
    last_diag: npt.NDArray[np.float64],
    waits: npt.NDArray[np.int64],
    waits_head: npt.NDArray[np.int64],
    waits_tail: npt.NDArray[np.int64],
    restarts: npt.NDArray[np.bool_],
    releases: npt.NDArray[np.bool_],
    fresh: ControllerState,
    max_age_s: float,
    hold_s: float,
    read_period_s: float,
    read_anchor_s: float,
) -> npt.NDArray[np.float64]:
    """``history`` (max_age_samples + 1, n, 6) keeps the state at the last samples (a ring);
    ``leader_index[f, k]`` is the newest leader sample follower f has heard at sample k (-1:
    none; ``NOT_SAMPLED``: f's companion took no sample there); older than
    ``max_age_samples`` it is LINK_LOST: the last command is held ``hold_samples``, then zero,
    as the companion's policy does (with ``float32``, as it decides: by the stamps' ages on
    the autopilot's clock against ``max_age_s`` and ``hold_s``). ``last_good[f]`` is the last
    sample f controlled on.
    ``pending`` (n, 2) holds the commands computed at the sample; follower f's acts
    ``delays[f, k]`` physics steps later (``delays`` of width 0: at once; -1: never), through
    f's queue (``queue`` (n_followers, depth, 2) of commands, ``queue_at`` their physics steps
    from the start, ``heads``/``tails`` the next to act and the next free, counting on), in
    the order of their samples.
    ``channels`` (3, 4), when not empty: the throttle and steering channels' (min, max, trim,
    dead zone) through which Rover reads each command, and its steer type
    (``rover_channels``, ``sitl.autopilot.channels``);
    ``float32`` rounds the states the controllers see. ``sampled[k]``: the autopilots sent
    ODOMETRY at sample k (``telemetry_samples``); at the others the commands are held.
    ``last_diag`` (n_followers, columns): each follower's last controller output, which every
    log row records (as a companion's diagnostics say its last). ``waits`` (n_followers,
    depth): a follower's samples whose leader state is from a later step than their own (a
    replayed companion that took its sample late, ``sitl.replay``), from ``waits_head`` to
    ``waits_tail``: each is taken at that later step, on its own state of its sample, and the
    samples after it wait behind it. ``restarts`` (n_followers, samples or 0): a companion
    process's first sample, where its controller starts as ``fresh``; ``releases`` (same): the
    step from which its autopilot stopped acting on its setpoints, and acted on none until the
    next (a replay of a companion that was killed and restarted).
    ``ahead_own`` ([companion] predict_own): each controller sees its own state at the instant
    its command acts, ``delays[f, ks]`` physics steps on (at most ``ahead_max_s``) or, in a
    replay, ``ahead_given[f, ks]`` s as the companion logged it, under the commands in
    ``acting`` (n_followers, kept, 3: from when the companion believes each acts, and the
    force and moment it sent, ``sent``), ``acting_n`` of them appended so far.
    ``read_period_s`` > 0: a command arriving at its step acts from the autopilots' next read
    of their RC input (``Rover::read_radio``, every ``read_period_s`` from ``read_anchor_s``;
    ``sitl.autopilot.rcin``), and needs ``delays``."""
    delayed = delays.shape[1] > 0
    depth_q = queue_at.shape[1]
    depth_w = waits.shape[1]
    dt_physics = dt_control_s / substeps
    depth = history.shape[0]
    for k in range(k_begin, k_end):
        t = k * dt_control_s
        slot = k % depth
        for i in range(x.shape[0]):
            for c in range(6):
                history[slot, i, c] = x[i, c]
        for f in range(follower_rows.shape[0]):
            i = follower_rows[f]
            j = leader_rows[f]
            # this step's sample, unless its leader state is from later (a replayed companion
            # that took it late) or an earlier one still waits: then it waits, in order
            ready = -1
            if sampled[k] and leader_index[f, k] != NOT_SAMPLED:
                if leader_index[f, k] > k or waits_tail[f] > waits_head[f]:
                    waits[f, waits_tail[f] % depth_w] = k
                    waits_tail[f] += 1
                else:
                    ready = k
            while waits_head[f] < waits_tail[f] or ready >= 0:
                if waits_head[f] < waits_tail[f]:
                    ks = waits[f, waits_head[f] % depth_w]
                    if leader_index[f, ks] > k:
                        break
                    waits_head[f] += 1
                else:
                    ks = ready
                    ready = -1
                idx = leader_index[f, ks]
                lag = ks - idx
                if restarts.shape[1] > 0 and restarts[f, ks]:
                    states[f] = fresh
                    last_good[f] = -1
                    acting_n[f] = 0  # a new companion keeps no commands yet
                    sent[f, 0] = 0.0
                    sent[f, 1] = 0.0
                stale = idx < 0 or lag > max_age_samples
                expired = last_good[f] < 0 or ks - last_good[f] > hold_samples
                t_seen = ks * dt_control_s
                age = lag * dt_control_s
                if float32:
                    # the autopilot's clock in whole microseconds, as ODOMETRY stamps it; the
                    # companion judges the ages on it
                    t_seen = micros(clock0_s + ks * dt_control_s) * 1e-6
                    if not stale:
                        age = t_seen - micros(clock0_s + idx * dt_control_s) * 1e-6
                        stale = age > max_age_s
                    if not expired:
                        held = t_seen - micros(clock0_s + last_good[f] * dt_control_s) * 1e-6
                        expired = held > hold_s
                ahead = 0.0
                if ahead_given.shape[1] > 0:
                    # a replay: as far ahead as the networked companion brought it
                    ahead = ahead_given[f, ks]
                elif ahead_own and delayed and delays[f, ks] > 0:
                    # [companion] predict_own: to the instant this command acts (the engine
                    # knows the delay it drew), at most as far as a companion brings it
                    ahead = min(delays[f, ks] * dt_physics, ahead_max_s)
                if ks < engage_k:
                    pending[i, 0] = 0.0
                    pending[i, 1] = 0.0
                elif stale:
                    # no leader state young enough: hold, then zero; the controller waits
                    if expired:
                        pending[i, 0] = 0.0
                        pending[i, 1] = 0.0
                        sent[f, 0] = 0.0
                        sent[f, 1] = 0.0
                else:
                    own = _seen(history[ks % depth, i], float32)
                    lead = _seen(history[idx % depth, j], float32)
                    if ahead > 0.0:
                        # under the commands the companion believes acting until then
                        pf = params[f]
                        own = predict_own_over(
                            own,
                            t_seen,
                            ahead,
                            _in_order(acting[f], acting_n[f]),
                            pf.surge_inertia_kg,
                            pf.yaw_inertia_kgm2,
                            pf.zeta_m,
                        )
                    if predict and (lag != 0 or ahead > 0.0):
                        lead = predict_pose(lead, age + ahead)
                    new_state, out = follower_step(
                        params[f], states[f], own, lead, obstacles, t_seen + ahead
                    )
                    states[f] = new_state
                    pending[i, 0] = clip_symmetric(out.surge_force_n, limits[i, 0])
                    pending[i, 1] = clip_symmetric(out.yaw_moment_nm, limits[i, 1])
                    sent[f, 0] = _as_sent(out.surge_force_n, limits[i, 0])
                    sent[f, 1] = _as_sent(out.yaw_moment_nm, limits[i, 1])
                    if channels.shape[0] > 0:
                        pending[i, 0], pending[i, 1] = rover_applied(
                            pending[i, 0],
                            pending[i, 1],
                            limits[i, 0],
                            limits[i, 1],
                            (channels[0, 0], channels[0, 1], channels[0, 2], channels[0, 3]),
                            (channels[1, 0], channels[1, 1], channels[1, 2], channels[1, 3]),
                            channels[2, 0],
                            channels[2, 1] != 0,
                        )
                    write_output_row(out, last_diag[f])
                    last_good[f] = ks
                if ahead_own and ks >= engage_k:
                    # when the companion believes this sample's command acts, as it sends it
                    # (usvlink.companion.loop: in the order they arrive)
                    n = acting_n[f]
                    acts = t_seen + ahead
                    if n > 0:
                        acts = max(acts, acting[f, (n - 1) % acting.shape[1], 0])
                    acting[f, n % acting.shape[1], 0] = acts
                    acting[f, n % acting.shape[1], 1] = sent[f, 0]
                    acting[f, n % acting.shape[1], 2] = sent[f, 1]
                    acting_n[f] = n + 1
                if delayed and ks > 0 and delays[f, ks] >= 0:
                    q = tails[f] % depth_q
                    queue_at[f, q] = read_radio_step(
                        ks * substeps + delays[f, ks], dt_physics, read_period_s, read_anchor_s
                    )
                    queue[f, q, 0] = pending[i, 0]
                    queue[f, q, 1] = pending[i, 1]
                    tails[f] += 1
            if releases.shape[1] > 0 and releases[f, k]:
                # the autopilot's output is zero from this step (HOLD, an expired override)
                q = tails[f] % depth_q
                queue_at[f, q] = k * substeps
                queue[f, q, 0] = 0.0
                queue[f, q, 1] = 0.0
                tails[f] += 1
        if not delayed or k == 0:  # the commands act at their sample
            for f in range(follower_rows.shape[0]):
                i = follower_rows[f]
                model.commands[i, 0] = pending[i, 0]
                model.commands[i, 1] = pending[i, 1]
        if k % log_every == 0:
            row = k // log_every
            t_log[row] = t
            for f in range(follower_rows.shape[0]):
                for c in range(diag.shape[2]):
                    diag[row, f, c] = last_diag[f, c]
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
            if not delayed or k == 0:
                x = advance(t, x, dt_physics, substeps, model)
            else:
                # each follower's commands from their own delays on, the previous one before
                for step in range(substeps):
                    g = k * substeps + step
                    for f in range(follower_rows.shape[0]):
                        while heads[f] < tails[f] and queue_at[f, heads[f] % depth_q] <= g:
                            q = heads[f] % depth_q
                            i = follower_rows[f]
                            model.commands[i, 0] = queue[f, q, 0]
                            model.commands[i, 1] = queue[f, q, 1]
                            heads[f] += 1
                    x = advance(t + step * dt_physics, x, dt_physics, 1, model)
    return x


@jitable
def _as_sent(value: float, limit: float) -> float:
    """A force or moment as the companion keeps what it sent: its setpoint in [-1, 1] times
    the limit (``usvlink.companion.loop``), the same floats."""
    return max(-1.0, min(1.0, value / limit)) * limit


@jitable
def _in_order(ring: npt.NDArray[np.float64], n: int) -> npt.NDArray[np.float64]:
    """The rows a ring of ``n`` appended so far still holds, oldest first."""
    depth = ring.shape[0]
    kept = min(n, depth)
    out = np.empty((kept, ring.shape[1]))
    for r in range(kept):
        out[r] = ring[(n - kept + r) % depth]
    return out


@jitable
def _seen(row: npt.NDArray[np.float64], float32: bool) -> VesselPose:
    """A truth row (x, y, psi, u, v, r) as a controller sees it: with ``float32``, as
    ODOMETRY carries it and the companion decodes it (the yaw through the float32 quaternion
    of ``yaw_quaternion`` and back by ``quaternion_yaw``, not float32(psi))."""
    if float32:
        w = np.float64(np.float32(math.cos(0.5 * row[2])))
        z = np.float64(np.float32(math.sin(0.5 * row[2])))
        return VesselPose(
            np.float64(np.float32(row[0])),
            np.float64(np.float32(row[1])),
            math.atan2(2.0 * (w * z), 1.0 - 2.0 * (z * z)),
            np.float64(np.float32(row[3])),
            np.float64(np.float32(row[4])),
            np.float64(np.float32(row[5])),
        )
    return VesselPose(row[0], row[1], row[2], row[3], row[4], row[5])


#: MANUAL's and the motors' parameters the offline loop takes only at these values, and why
OFFLINE_MOTOR_DEFAULTS: dict[str, tuple[float, str]] = {
    "MOT_SLEWRATE": (0.0, "without the throttle slew"),
    "MOT_REV_DELAY": (0.0, "without the reversal delay"),
    "MOT_THR_MAX": (100.0, "with the whole throttle range"),
    "MOT_THR_MIN": (0.0, "with throttle outputs that start at zero"),
    "MOT_THST_EXPO": (0.0, "with a linear thrust curve"),
    "MOT_THST_ASYM": (1.0, "with symmetric skid-steering motors"),
    "MOT_STR_THR_MIX": (0.5, "with the skid-steering mixer's fair scaling"),
    "MANUAL_STR_EXPO": (0.0, "with the steering as read"),
}
#: of those, the ones a boat with a steering servo does not use
SKID_ONLY = frozenset({"MOT_THST_ASYM", "MOT_STR_THR_MIX"})


def rover_channels(world: World) -> npt.NDArray[np.int64]:
    """How the networked autopilot reads and mixes every setpoint, from the vessels' parameter
    file: the throttle (RC3) and steering (RC1) channels' (min, max, trim, dead zone), then
    (``PILOT_STEER_TYPE``, 1 for a skid-steering boat else 0, 0, 0). The offline loop has no
    main loop to slew the throttle or delay its reversal on, and applies the motors' output
    stage at the firmware's defaults, so a file that sets any of them otherwise is refused
    (``OFFLINE_MOTOR_DEFAULTS``)."""
    p = ParameterTable({}, world.autopilot.params)
    skid = skid_steering((int(p["SERVO1_FUNCTION"]), int(p["SERVO3_FUNCTION"])))
    for name, (default, why) in OFFLINE_MOTOR_DEFAULTS.items():
        if p[name] != default and (skid or name not in SKID_ONLY):
            raise ScenarioError(
                f"sim.autopilot.params.{name}",
                f"{p[name]:g}; the offline loop applies Rover's setpoint path {why}: set "
                f"{default:g}, what the companion's setpoints assume, or leave "
                "sim.offline.quantise_commands off",
            )
    rows = [[int(p[f"RC{n}_{k}"]) for k in ("MIN", "MAX", "TRIM", "DZ")] for n in (3, 1)]
    rows.append([int(p["PILOT_STEER_TYPE"]), int(skid), 0, 0])
    return np.array(rows, dtype=np.int64)


def actuation_delays(world: World, k_last: int) -> npt.NDArray[np.int64]:
    """(n_followers, k_last + 1) physics steps from each sample (of the grid,
    ``World.offline_grid_hz``) to its command's action, or (n_followers, 0) when every command acts
    at its sample (the ideal loop). Drawn from ``[sim.offline] actuation_delay_weights``
    (seeded by the radio's seed) on top of ``actuation_delay_s``. A drawn delay may reach past
    the next sample: the kernel acts on each follower's commands in their samples' order, so a
    command drawn to act before its predecessor waits for it, as a companion's setpoints
    leave in order."""
    timing = world.sim.offline
    n = len(world.fleet.followers)
    base = round(timing.actuation_delay_s * world.sim.physics_rate_hz)
    if base == 0 and not timing.actuation_delay_weights:
        return np.zeros((n, 0), dtype=np.int64)
    delays = np.full((n, k_last + 1), base, dtype=np.int64)
    weights = np.array(timing.actuation_delay_weights, dtype=float)
    if weights.size:
        rng = np.random.default_rng([world.sim.radio.seed, ACTUATION_STREAM])
        delays += rng.choice(weights.size, size=delays.shape, p=weights / weights.sum())
    return delays


#: the actuation delays' random stream, apart from the radio's
ACTUATION_STREAM = 0xAC7


ProgressCallback = Callable[[float, float], None]


def leader_schedule(
    world: World,
    k_last: int,
    pipeline_s: float,
    sampled: npt.NDArray[np.bool_] | None = None,
) -> npt.NDArray[np.int64]:
    """(n_followers, k_last + 1): the newest sample of its leader each follower has heard at
    each of its samples, over the scenario's radio (``sitl.comms``; range is not applied
    offline: a pair beyond it has already left its bounds). The first sample has the leader's
    initial state, as a networked follower has the leader's broadcasts from before its start;
    until the first broadcast arrives it then holds its command. With ``sampled``
    (``telemetry_samples``), states are sent and heard at those samples only; between them a
    follower's entry is that of its last one."""
    fleet = world.fleet
    all_k = np.arange(k_last + 1)
    ks = all_k if sampled is None else np.flatnonzero(sampled)
    times = ks / world.offline_grid_hz
    model = world.sim.radio.link_model()
    rows = []
    for f in fleet.followers:
        heard = newest_delivered(
            model, fleet.index_of(f.leader_id), fleet.index_of(f.id), times, pipeline_s
        )
        heard = np.where(heard >= 0, ks[np.maximum(heard, 0)], -1)
        if sampled is not None:  # each sample's entry until the next one
            heard = heard[np.searchsorted(ks, all_k, side="right") - 1]
        rows.append(heard)
    schedule = np.array(rows, dtype=np.int64).reshape(len(rows), k_last + 1)
    schedule[:, 0] = np.maximum(schedule[:, 0], 0)
    return schedule


def odometry_steps(world: World, k_last: int) -> npt.NDArray[np.int64]:
    """The grid steps (``World.offline_grid_hz``, counted from the autopilots' boot, ``[companion]
    start_s`` before the offline start) at which the autopilots send ODOMETRY, up to the
    offline step ``k_last``, as the networked autopilots' main loop does (``SCHED_LOOP_RATE``,
    ``sitl.autopilot.streams.LoopClock``): asked for at boot, the stream is due every capped
    interval of the control rate and sent on the first loop tick at or after, which the
    simulator reaches at the first physics step at or after it (``sitl.clock.steps_until``)."""
    return _odometry_steps(*_stream_key(world, k_last))


def _stream_key(world: World, k_last: int) -> tuple[int, float, float, int]:
    """What the autopilots' ODOMETRY schedule depends on: the loop rate, the control and grid
    rates and the last grid step counted from boot."""
    loop = autopilot_loop(world.autopilot.params)
    grid_hz = world.offline_grid_hz
    return loop.rate_hz, world.control_rate_hz, grid_hz, k_last + _start_step(world)


def _start_step(world: World) -> int:
    """The offline start's grid step, counted from the autopilots' boot."""
    return round(world.fleet.companion.start_s * world.offline_grid_hz)


@functools.lru_cache(maxsize=8)
def _odometry_steps(
    loop_rate_hz: int, control_rate_hz: float, grid_hz: float, end: int
) -> npt.NDArray[np.int64]:
    """``odometry_steps`` up to the grid step ``end`` from boot (read-only: kept for the next
    seed of a scenario, which has the same)."""
    loop = LoopClock(loop_rate_hz)
    dt_grid = 1.0 / grid_hz
    interval = loop.cap(1.0 / control_rate_hz)
    due = np.arange(1, math.ceil((end + 1) * dt_grid / interval) + 2, dtype=np.float64) * interval
    # steps_until(0, tick, dt) of every tick
    steps = np.maximum(0, np.ceil((loop.ticks_at_or_after(due) - SAME_INSTANT_S) / dt_grid))
    steps = steps.astype(np.int64)
    steps = steps[steps <= end]
    steps.flags.writeable = False
    return steps


def first_sample_s(world: World) -> float:
    """Offline seconds from the start to the autopilots' first ODOMETRY at or after it: 0 when
    the loop streams evenly or its ticks fall on the control grid at the start; on an off-grid
    loop, the networked leader's companion sets AUTO at that sample (its path starts there)
    and a follower's companion asks for MANUAL there."""
    if loop_pattern(autopilot_loop(world.autopilot.params), world.control_rate_hz) is None:
        return 0.0
    offset = _start_step(world)
    steps = odometry_steps(world, round(world.offline_grid_hz))  # the first second
    later = steps[steps >= offset]
    return float(later[0] - offset) / world.offline_grid_hz if len(later) else 0.0


def telemetry_samples(world: World, k_last: int) -> npt.NDArray[np.bool_]:
    """(k_last + 1,): the offline grid steps at which the autopilots send ODOMETRY
    (``odometry_steps``); every step when the loop lets the control rate through evenly.
    Step 0 is kept: the offline start."""
    mask = np.ones(k_last + 1, dtype=np.bool_)
    loop = autopilot_loop(world.autopilot.params)
    if loop_pattern(loop, world.control_rate_hz) is None:
        return mask
    mask[:] = False
    steps = odometry_steps(world, k_last) - _start_step(world)
    mask[steps[steps >= 0]] = True
    mask[0] = True
    return mask


def held_params(
    world: World, params: tuple[FollowerParams, ...], k_last: int
) -> list[tuple[int, tuple[FollowerParams, ...]]]:
    """(first offline step, the followers' parameters) from the start to ``k_last``: the hold
    the authority limit assumes, as the companions judge it at every sample from their
    stream (``usvlink.control.sampling.StampWindow``, from ``HOLD_JUDGED_FROM`` stamps on; the
    stream's whole-microsecond stamps from boot, ``odometry_steps``). One entry, ``params``,
    when the loop streams the control rate evenly."""
    loop = autopilot_loop(world.autopilot.params)
    if loop_pattern(loop, world.control_rate_hz) is None:
        return [(0, params)]
    schedule = _hold_schedule(*_stream_key(world, k_last), _start_step(world))
    out: list[tuple[int, tuple[FollowerParams, ...]]] = [(0, params)]
    for k, hold in schedule:
        entry = (k, _params_held(world, [hold] * len(params)))
        if k == out[-1][0]:
            out[-1] = entry
        else:
            out.append(entry)
    return out


@functools.lru_cache(maxsize=8)
def _hold_schedule(
    loop_rate_hz: int, control_rate_hz: float, grid_hz: float, end: int, offset: int
) -> tuple[tuple[int, float], ...]:
    """(offline step, hold) wherever the judged hold changes (the same for every seed of a
    scenario: kept for the next)."""
    dt_grid = 1.0 / grid_hz
    period_s = 1.0 / control_rate_hz
    judge = StampWindow()
    out: list[tuple[int, float]] = []
    hold = period_s
    for k in _odometry_steps(loop_rate_hz, control_rate_hz, grid_hz, end).tolist():
        judge.add(micros(k * dt_grid))  # as ODOMETRY stamps it
        if len(judge) < HOLD_JUDGED_FROM:
            continue
        judged = judge.hold_s(period_s)
        if judged != hold:
            hold = judged
            out.append((max(0, k - offset), hold))
    return tuple(out)


def rc_read_period_s(world: World) -> float:
    """How often the autopilots read a setpoint's override (``Rover::read_radio`` on their
    main loop, ``sitl.autopilot.rcin``); 0 with ``[sim.autopilot] rc_input = "on_arrival"``,
    where a command acts as it arrives."""
    return read_radio_period_s(
        world.autopilot.rc_input, autopilot_loop(world.autopilot.params).rate_hz
    )


def run_closed_loop(
    world: World,
    progress: ProgressCallback | None = None,
    chunk_s: float = 5.0,
    replay: NetworkedTiming | None = None,
) -> OfflineRecord:
    """Simulate the scenario's whole duration; ``progress(t_sim, duration)`` after each chunk.
    ``replay``: a networked run's own timing (``sitl.replay``) instead of the scenario's models of
    the radio, the actuation delays and the hold."""
    if world.sim.leader_waypoints:
        raise ScenarioError(
            "sim.leader_waypoints",
            "the offline engine sails the scripted sim.leader_path only; sail a route "
            "networked (sitl run, sitl fleet)",
        )
    scenario = world.fleet
    # the control rate, unless the loop's ticks are between (a replay: the physics steps)
    grid_hz = world.offline_grid_hz if replay is None else replay.grid_hz
    dt_c = 1.0 / grid_hz
    substeps = round(world.sim.physics_rate_hz / grid_hz)
    log_every = round(grid_hz / world.log_rate_hz)
    k_last = round(scenario.duration_s * grid_hz)
    n_log = k_last // log_every + 1

    model = build_fleet_model(world)
    # the leader's path starts at its autopilot's first sample at or after the start; until
    # then it lies at rest, as a hull without commands
    scheduled = model.kinds == KIND_SCHEDULE
    lead_s = first_sample_s(world) if replay is None else replay.path_start_s
    k_lead = round(lead_s * grid_hz)
    model.schedule_start_s[scheduled] = lead_s
    if k_lead > 0:
        model.kinds[scheduled] = KIND_HULL
    x = initial_fleet_state(world, model)
    followers = scenario.followers
    follower_rows = np.array([scenario.index_of(v.id) for v in followers], dtype=np.int64)
    leader_rows = np.array([scenario.index_of(v.leader_id) for v in followers], dtype=np.int64)
    params = tuple(follower_params(scenario, v.id) for v in followers)
    states: list[ControllerState]
    if HAVE_NUMBA:
        from numba.typed import List

        states = List([initial_state() for _ in followers])
    else:
        states = [initial_state() for _ in followers]
    limits = np.array([(v.max_surge_force_n, v.max_yaw_moment_nm) for v in scenario.vessels])
    obstacles = world.obstacle_table()
    n = len(scenario.vessels)
    t_log = np.zeros(n_log)
    truth = np.zeros((n_log, n, 6))
    applied = np.zeros((n_log, n, 2))
    saturated = np.zeros((n_log, n))
    diag = np.zeros((n_log, len(followers), len(DIAGNOSTIC_COLUMNS)))
    last_diag = np.zeros((len(followers), len(DIAGNOSTIC_COLUMNS)))

    timing = world.sim.offline
    sampled = telemetry_samples(world, k_last) if replay is None else replay.sampled
    delays = actuation_delays(world, k_last) if replay is None else replay.delays
    read_period_s = rc_read_period_s(world)
    if replay is None:
        read_anchor_s = timing.rc_read_offset_s - scenario.companion.start_s
    else:
        read_anchor_s = -replay.start_s  # the networked run's own steps, on its clock
    if read_period_s > 0.0 and delays.shape[1] == 0:
        delays = np.zeros((len(followers), k_last + 1), dtype=np.int64)  # read, not at once
    cc = scenario.companion
    max_age_samples = math.floor(cc.leader_max_age_s * grid_hz + 1e-9)
    hold_samples = math.floor(cc.hold_last_s * grid_hz + 1e-9)
    history = np.zeros((max_age_samples + 1, n, 6))
    pending = np.zeros((n, 2))
    # each follower's commands in flight: as many as can be between a sample and its action
    read_steps = math.ceil(read_period_s * world.sim.physics_rate_hz)
    depth_q = (int(delays.max(initial=0)) + read_steps) // substeps + 3  # and a release
    queue = np.zeros((len(followers), depth_q, 2))
    queue_at = np.zeros((len(followers), depth_q), dtype=np.int64)
    heads = np.zeros(len(followers), dtype=np.int64)
    tails = np.zeros(len(followers), dtype=np.int64)
    if replay is None:
        leader_index = leader_schedule(
            world, k_last, timing.leader_age_s, None if sampled.all() else sampled
        )
        holds = held_params(world, params, k_last)
    else:
        leader_index = replay.leader_index
        holds = replayed_params(world, replay.hold_s)
    # samples that wait for a leader state from a later step: as many as that can be later
    ahead = leader_index - np.arange(leader_index.shape[1])
    depth_w = int(ahead.max(initial=0)) + 2
    waits = np.zeros((len(followers), depth_w), dtype=np.int64)
    waits_head = np.zeros(len(followers), dtype=np.int64)
    waits_tail = np.zeros(len(followers), dtype=np.int64)
    last_good = np.full(len(followers), -1, dtype=np.int64)
    predict = cc.predict_leader
    channels = rover_channels(world) if timing.quantise_commands else np.zeros((0, 4), np.int64)
    no_events = np.zeros((len(followers), 0), dtype=np.bool_)
    restarts = no_events if replay is None else replay.restarts
    ahead_given = np.zeros((len(followers), 0)) if replay is None else replay.ahead_s
    # [companion] predict_own: each follower's last commands as its companion keeps them, from
    # when it believes each acts (usvlink.companion.loop), and its last setpoint
    acting = np.zeros((len(followers), OWN_ACTING_KEPT, 3))
    acting_n = np.zeros(len(followers), dtype=np.int64)
    sent = np.zeros((len(followers), 2))
    releases = no_events if replay is None else replay.releases

    chunk = max(1, round(chunk_s * grid_hz))
    start = time.perf_counter()
    k = 0
    while k <= k_last:
        k_end = min(k + chunk, k_last + 1)
        # the followers' parameters from k, and a chunk ends where they change
        current = [q for k_from, q in holds if k_from <= k][-1]
        k_end = min([k_end, *(k_from for k_from, _ in holds if k < k_from)])
        if k < k_lead:
            k_end = min(k_end, k_lead)
        elif k_lead > 0:
            model.kinds[scheduled] = KIND_SCHEDULE
        x = _closed_loop(
            x,
            model,
            current,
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
            history,
            leader_index,
            max_age_samples,
            hold_samples,
            last_good,
            predict,
            cc.predict_own,
            OWN_AHEAD_SAMPLES / world.control_rate_hz,
            ahead_given,
            acting,
            acting_n,
            sent,
            delays,
            pending,
            queue,
            queue_at,
            heads,
            tails,
            channels,
            timing.float32_telemetry,
            round(timing.engage_s * grid_hz),
            scenario.companion.start_s,
            sampled,
            last_diag,
            waits,
            waits_head,
            waits_tail,
            restarts,
            releases,
            initial_state(),
            cc.leader_max_age_s,
            cc.hold_last_s,
            read_period_s,
            read_anchor_s,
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
        leader_index=leader_index,
        actuation_delays=delays,
        sampled=sampled,
        physics_rate_hz=world.sim.physics_rate_hz,
        grid_hz=grid_hz,
        final_states=list(states),
        wall_time_s=wall,
    )


def last_taken(taken: npt.NDArray[np.bool_]) -> npt.NDArray[np.int64]:
    """At each step, the last step at or before it that is ``taken`` (0 before the first)."""
    return np.maximum.accumulate(np.where(taken, np.arange(taken.size), 0))


def _params_held(world: World, holds: Sequence[float]) -> tuple[FollowerParams, ...]:
    """The followers' parameters for commands held ``holds`` (one per follower, in order)."""
    followers = world.fleet.followers
    return tuple(
        follower_params(world.fleet, v.id, h) for v, h in zip(followers, holds, strict=True)
    )


def replayed_params(
    world: World, hold_s: npt.NDArray[np.float64]
) -> list[tuple[int, tuple[FollowerParams, ...]]]:
    """``held_params`` from the holds each companion assumed (``NetworkedTiming.hold_s``)."""
    changes = np.flatnonzero(np.any(np.diff(hold_s, axis=1) != 0.0, axis=0)) + 1
    return [(k, _params_held(world, hold_s[:, k].tolist())) for k in [0, *changes.tolist()]]


def outside_masks(world: World, record: OfflineRecord) -> dict[int, npt.NDArray[np.int64]]:
    col = DIAGNOSTIC_COLUMNS.index("outside_mask")
    return {
        v.id: record.diagnostics[:, f, col].astype(np.int64)
        for f, v in enumerate(world.fleet.followers)
    }


#: Per-sample link columns an offline follower's time series adds to the controller's, named as
#: a networked companion's diagnostics name them
LINK_COLUMNS = ("leader_age_s", "actuation_delay_s")


def taken_samples(record: OfflineRecord) -> npt.NDArray[np.bool_]:
    """(n_followers, samples): the samples each follower's controller took, and queued a
    command for (the kernel's condition)."""
    return record.sampled & (record.leader_index != NOT_SAMPLED)


def acted_delays(record: OfflineRecord) -> npt.NDArray[np.int64]:
    """``record.actuation_delays`` as the kernel acted on them: each follower's commands act in
    their samples' order, so one drawn to act before its predecessor acted with it (-1:
    never). A replay's recorded delays are already so."""
    delays = record.actuation_delays
    if delays.shape[1] == 0:  # every command acts at its sample
        return delays
    substeps = round(record.physics_rate_hz / record.grid_hz)
    k = np.arange(delays.shape[1], dtype=np.int64)
    queued = taken_samples(record) & (delays >= 0)
    queued[:, 0] = False  # the first sample's command acts at once, outside the queue
    acted = np.maximum.accumulate(np.where(queued, k * substeps + delays, -1), axis=1)
    out = np.where(queued, acted - k * substeps, delays)
    out[:, 0] = np.where(delays[:, 0] >= 0, 0, delays[:, 0])
    return out


def link_series(world: World, record: OfflineRecord) -> npt.NDArray[np.float64]:
    """(m, n_followers, 2) at each log sample: the age of the newest leader state the follower
    had heard (``leader_schedule``; NaN before any) and the delay from its sample to its
    command's action (``acted_delays``), in seconds."""
    rate = record.grid_hz
    log_every = round(rate / world.log_rate_hz)
    rows = np.arange(len(record.t_s)) * log_every
    out = np.zeros((len(rows), len(world.fleet.followers), len(LINK_COLUMNS)))
    schedule = record.leader_index
    acted = acted_delays(record)
    taken = taken_samples(record)
    for f in range(schedule.shape[0]):
        # at each row, the follower's last sample at or before it (a replay's companions
        # sample on their own phases)
        ks = last_taken(schedule[f] != NOT_SAMPLED)[rows]
        idx = schedule[f, ks]
        out[:, f, 0] = np.where(idx >= 0, (ks - idx) / rate, np.nan)
        if record.actuation_delays.shape[1]:
            # the delay of the last sample's command
            steps = acted[f, last_taken(taken[f])[rows]]
            out[:, f, 1] = np.where(steps >= 0, steps / record.physics_rate_hz, np.nan)
    return out


def write_run_directory(
    world: World, record: OfflineRecord, out_dir: Path, extra: dict[str, object]
) -> dict[str, object]:
    """Write scenario, per-vessel time series and summary; return the summary."""
    create_run_directory(out_dir)
    write_scenario(out_dir, world.fleet.source, world.resolved())
    write_obstacles(out_dir, world.obstacle_table(), [o.id for o in world.obstacles])
    columns = [*DIAGNOSTIC_COLUMNS, *LINK_COLUMNS]
    extra_series = np.concatenate([record.diagnostics, link_series(world, record)], axis=2)
    with Recorder(world, out_dir, follower_extra=columns) as recorder:
        recorder.append(
            record.t_s,
            record.truth,
            record.applied,
            record.saturated,
            follower_extra=extra_series,
        )
    summary = summarise(
        world,
        "offline",
        record.t_s,
        record.truth,
        outside_masks(world, record),
        extra,
        record.applied,
    )
    write_summary(out_dir, summary)
    return summary


def run_offline(
    world: World,
    out_dir: Path,
    progress: ProgressCallback | None = None,
    replay: NetworkedTiming | None = None,
) -> dict[str, object]:
    """Check the start conditions, run the world offline (``replay``: on a networked run's
    timing, ``sitl.replay``) and write its run directory."""
    check_funnel_conditions(world.fleet, world.initial_poses(), world.obstacle_table())
    record = run_closed_loop(world, progress, replay=replay)
    fleet = world.fleet
    saturation = {
        str(v.id): float(record.saturated[:, i].mean()) for i, v in enumerate(fleet.vessels)
    }
    extra: dict[str, object] = {
        WALL_CLOCK: {"wall_time_s": record.wall_time_s},
        "jit": HAVE_NUMBA,
        "hulls": {str(v.id): s.hull for v, s in zip(fleet.vessels, world.vessels, strict=True)},
        "saturated_fraction": saturation,
        "avoid_radius_m": {
            str(v.id): follower_params(fleet, v.id).avoid_radius_m for v in fleet.followers
        },
    }
    extra["leader_age_used_ms"] = leader_ages_used_ms(world, record)
    if replay is not None:
        extra["replayed_timing"] = {
            "from": str(replay.source),
            "approximated": replay.notes,
            "followed": replay.followed,
        }
    log.info("closed loop of %.1f s simulated in %.2f s", world.duration_s, record.wall_time_s)
    return write_run_directory(world, record, out_dir, extra)


def leader_ages_used_ms(world: World, record: OfflineRecord) -> dict[str, dict[str, float] | None]:
    """Per follower, the age of the leader state at the samples that used one (not older than
    ``leader_max_age_s``): p50, p99, max in ms, as the networked companions report it."""
    rate = record.grid_hz
    schedule = record.leader_index
    max_age = math.floor(world.fleet.companion.leader_max_age_s * rate + 1e-9)
    out: dict[str, dict[str, float] | None] = {}
    for f, v in enumerate(world.fleet.followers):
        lag = np.arange(schedule.shape[1]) - schedule[f]
        used = lag[(schedule[f] >= 0) & (lag <= max_age) & record.sampled] / rate * 1e3
        out[str(v.id)] = (
            None
            if not len(used)
            else {
                "p50": float(np.percentile(used, 50)),
                "p99": float(np.percentile(used, 99)),
                "max": float(used.max()),
                "samples": len(used),
            }
        )
    return out
