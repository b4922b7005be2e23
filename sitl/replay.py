"""A networked run's own timing, for ``sitl offline --timing-from RUN_DIR`` to replay.

A run paced by the wall clock has timing no seed can draw again: which samples each companion
took, how old its leader's state was at each, and on which physics step each setpoint was taken.
``sitl fleet`` records all of it: each follower's companion writes its samples
(``samples-<id>.csv``, ``usvlink.companion.samplelog``), and each simulated autopilot the
setpoints it took from its companion (``setpoints-<id>.csv``: the sample each answers, from
the ``MANUAL_CONTROL.aux1`` tag, and the ms it was taken). ``read_networked_timing`` turns
them into the offline engine's per-sample schedule, so that the offline loop can be compared
with that one run sample by sample; read as Rover reads it (``[sim.autopilot] rc_input``),
each acts from the autopilot's next read of its RC input after that, on its clock from boot
(``sitl.autopilot.rcin``).

A companion that took a sample late may have had a leader state from after it; the offline
loop then takes that sample when it has simulated that state, on the follower's own state of
its sample, as the companion did. What a replay approximates is counted, not hidden
(``NetworkedTiming.notes``): a leader state stamped before the start is taken as the start's
(exact while the leader lay at rest there), and a sample at which the companion had no fresh
obstacle report is replayed with the scenario's obstacles, as every offline sample is.

A companion that was killed and restarted is replayed too. Its sample log has a header row for
each process, and the offline controller starts afresh at the first sample of each. Meanwhile
the autopilot acted on the last setpoint until a failsafe put it in HOLD (or, reading on
arrival, until its override expired, ``RC_OVERRIDE_TIME``): each simulated autopilot records
who set its actuators from when (``outputs-<id>.csv``), and the offline loop zeroes the
commands where the companion's setpoints stopped acting. A run in which a follower's
autopilot set its actuators itself (RTL, GUIDED, another sender's overrides) is not replayed,
nor a record whose times are off the physics steps.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from sitl.autopilot.rcin import read_radio_step
from sitl.autopilot.vehicle import OutputSource
from sitl.offline import NOT_SAMPLED, last_taken, rc_read_period_s
from sitl.scenario import World
from usvlink.companion.samplelog import SAMPLE_LOG_COLUMNS
from usvlink.errors import RunDirectoryError
from usvlink.rundir import (
    OUTPUT_LOG_COLUMNS,
    SETPOINT_LOG_COLUMNS,
    output_log_path,
    read_timeseries,
    sample_log_path,
    setpoint_log_path,
)

#: How far (in physics steps) a recorded time may lie from one.
ON_GRID = 1e-3


@dataclass(frozen=True)
class NetworkedTiming:
    """Per follower (scenario order) and offline sample: what the networked loop did."""

    grid_hz: float  # the samples' grid: the physics steps (each ODOMETRY stream has its phase)
    leader_index: npt.NDArray[np.int64]  # (n_followers, k_last + 1): ``_closed_loop``'s
    delays: npt.NDArray[np.int64]  # (n_followers, k_last + 1): physics steps; -1 never acted
    hold_s: npt.NDArray[np.float64]  # (n_followers, k_last + 1): the hold assumed from there
    #: (n_followers, k_last + 1): a companion process's first sample (its controller starts)
    restarts: npt.NDArray[np.bool_]
    #: (n_followers, k_last + 1): from this step the companion's setpoints stopped acting
    #: (the autopilot's output is zero until the next one acts)
    releases: npt.NDArray[np.bool_]
    path_start_s: float  # when the leader's scripted path started, from the start
    #: (n_followers, k_last + 1): how far ahead the companion brought its own state
    #: ([companion] predict_own; 0 where it did not)
    ahead_s: npt.NDArray[np.float64]
    source: Path  # the networked run directory
    notes: dict[str, int] = field(default_factory=dict)  # what the replay approximated
    #: what it followed exactly that an unbroken run does not have (restarts, releases)
    followed: dict[str, int] = field(default_factory=dict)
    #: the simulated time of the replay's start (the autopilots booted that long before)
    start_s: float = 0.0

    @property
    def sampled(self) -> npt.NDArray[np.bool_]:
        """(k_last + 1,): a follower's companion took a sample there (and the start)."""
        sampled = np.any(self.leader_index != NOT_SAMPLED, axis=0)
        sampled[0] = True
        return sampled


def read_networked_timing(world: World, run_dir: Path) -> NetworkedTiming:
    """The timing of the networked run in ``run_dir`` of ``world``'s scenario."""
    summary = _networked_summary(run_dir)
    start_s = float(summary.get("summary_from_s") or 0.0)
    # the physics steps: each autopilot's ODOMETRY stream started when its companion asked
    physics_hz = grid_hz = world.sim.physics_rate_hz
    k_last = round(world.fleet.duration_s * grid_hz)
    followers = world.fleet.followers
    shape = (len(followers), k_last + 1)
    leader_index = np.full(shape, NOT_SAMPLED, dtype=np.int64)
    delays = np.full(shape, -1, dtype=np.int64)
    hold_s = np.full(shape, 1.0 / world.control_rate_hz)
    restarts = np.zeros(shape, dtype=np.bool_)
    releases = np.zeros(shape, dtype=np.bool_)
    ahead_s = np.zeros(shape)
    notes = {"leader_state_from_before_the_start": 0, "no_fresh_obstacle_report": 0}
    followed = {"companion_restarts": 0, "torn_sample_rows": 0, "own_state_brought_ahead": 0}
    max_ahead = math.floor(world.fleet.companion.leader_max_age_s * grid_hz + 1e-9)
    read_period_s = rc_read_period_s(world)

    def steps(t_s: npt.NDArray[np.float64], path: Path) -> npt.NDArray[np.int64]:
        exact = (t_s - start_s) * grid_hz
        k = np.rint(exact)
        if np.any(np.abs(exact - k) > ON_GRID):
            bad = float(t_s[np.argmax(np.abs(exact - k) > ON_GRID)])
            raise RunDirectoryError(f"{path}: t = {bad:.6f} s is off the physics steps")
        return k.astype(np.int64)

    for f, vessel in enumerate(followers):
        path = sample_log_path(run_dir, vessel.id)
        log = read_sample_log(path)
        followed["torn_sample_rows"] += log.torn_rows
        followed["companion_restarts"] += max(0, int(log.first.sum()) - 1)
        k = steps(log.t_s, path)
        keep = (k >= 0) & (k <= k_last)
        k, leader_t, hold, first = k[keep], log.leader_t_s[keep], log.hold_s[keep], log.first[keep]
        notes["no_fresh_obstacle_report"] += int((log.obstacles_used[keep] < 0).sum())
        heard = np.isfinite(leader_t)
        idx = np.full(k.size, -1, dtype=np.int64)
        idx[heard] = steps(leader_t[heard], path)
        before = heard & (idx < 0)
        notes["leader_state_from_before_the_start"] += int(before.sum())
        idx[before] = 0
        if np.any(idx - k > max_ahead):
            bad = float(log.t_s[keep][np.argmax(idx - k > max_ahead)])
            raise RunDirectoryError(
                f"{path}: the sample at t = {bad:.6f} s has a leader state from more than "
                "leader_max_age_s later"
            )
        leader_index[f, k] = idx
        restarts[f, k] = first
        ahead_s[f, k] = log.ahead_s[keep]
        # the samples whose own state the companion brought ahead over its estimates of the
        # delays ([companion] predict_own): the offline loop brings them as far
        followed["own_state_brought_ahead"] += int((log.ahead_s[keep] > 0.0).sum())
        # the hold assumed from each sample on, until the next
        hold_s[f, k] = hold
        hold_s[f] = hold_s[f, last_taken(leader_index[f] != NOT_SAMPLED)]

        spath = setpoint_log_path(run_dir, vessel.id)
        if not spath.exists():
            continue  # no setpoint acted (a run that ended before its companion engaged)
        cols = _read_record(spath, SETPOINT_LOG_COLUMNS)
        sample_s = cols["sample_ms"] / 1000.0
        ks = steps(sample_s, spath)
        inside = (ks >= 0) & (ks <= k_last)
        acted = np.rint(
            (cols["acted_ms"][inside] - cols["sample_ms"][inside]) / 1000.0 * physics_hz
        )
        delays[f, ks[inside]] = acted.astype(np.int64)
        releases[f] = _releases(
            output_log_path(run_dir, vessel.id),
            vessel.id,
            # the steps they acted from: the autopilot's next read of its RC input
            np.array(
                [
                    read_radio_step(int(h), 1.0 / physics_hz, read_period_s, -start_s)
                    for h in ks[inside] + delays[f, ks[inside]]
                ],
                dtype=np.int64,
            ),
            steps,
            k_last,
            physics_hz,
        )
    # the offline loop acts on a command of its first step at once (a companion engages
    # later: its arming and mode change take a sample)
    notes["sample_at_the_start_acted_at_once"] = int(np.sum(delays[:, 0] > 0))
    leaders = [v.id for v in world.fleet.vessels if v.follower is None]
    starts = [
        summary.get("autopilots", {}).get(str(vid), {}).get("path_start_s") for vid in leaders
    ]
    # on the physics steps, as the simulator started it (a float's last bit off the step
    # would start the path within it)
    known = [round((float(t) - start_s) * grid_hz) / grid_hz for t in starts if t is not None]
    return NetworkedTiming(
        grid_hz,
        leader_index,
        delays,
        hold_s,
        restarts,
        releases,
        max(0.0, min(known)) if known else 0.0,
        ahead_s,
        run_dir,
        {k: v for k, v in notes.items() if v},
        {k: v for k, v in {**followed, "releases": int(releases.sum())}.items() if v},
        start_s,
    )


def replay_world(world: World, run_dir: Path) -> World:
    """``world`` as the networked run in ``run_dir`` sailed it: its duration, the command path
    through MAVLink and Rover's RC reading, float32 ODOMETRY, and no engage delay of its own
    (the companions' samples say when they controlled)."""
    summary = _networked_summary(run_dir)
    if (apart := world.booted_apart()) is not None:
        raise RunDirectoryError(
            f"{run_dir}: {apart[0]} is {apart[1]} s: its companion's samples are on its own "
            "autopilot's clock, not the simulator's, and a replay takes them for the simulator's"
        )
    try:
        duration_s = float(summary["duration_s"])
    except (KeyError, TypeError, ValueError) as exc:
        raise RunDirectoryError(f"{run_dir}: summary.json has no duration_s: {exc}") from exc
    return world.variant(
        {
            "scenario.duration_s": duration_s,
            "sim.offline.quantise_commands": True,
            "sim.offline.float32_telemetry": True,
            "sim.offline.engage_s": 0.0,
        }
    )


def _networked_summary(run_dir: Path) -> dict[str, Any]:
    """``run_dir``'s summary, refused when there is none or it is an offline run's."""
    try:
        summary = json.loads((run_dir / "summary.json").read_text())
    except (OSError, ValueError) as exc:
        raise RunDirectoryError(f"{run_dir}: no networked summary to replay: {exc}") from exc
    if not isinstance(summary, dict):
        raise RunDirectoryError(f"{run_dir}: summary.json is not an object")
    if summary.get("mode") == "offline":
        raise RunDirectoryError(f"{run_dir}: an offline run; replay a networked one")
    return summary


def _releases(
    path: Path,
    vessel_id: int,
    acted: npt.NDArray[np.int64],
    steps: Callable[[npt.NDArray[np.float64], Path], npt.NDArray[np.int64]],
    k_last: int,
    physics_hz: float,
) -> npt.NDArray[np.bool_]:
    """(k_last + 1,): the steps from which the follower's autopilot stopped acting on its
    companion's setpoints (``acted``: the steps they acted from), as its output record at
    ``path`` says: from them no force acts until a new setpoint does. No record (a run
    directory from before it existed) releases nothing."""
    released = np.zeros(k_last + 1, dtype=np.bool_)
    if not path.exists():
        return released
    cols = _read_record(path, OUTPUT_LOG_COLUMNS)
    codes = cols["source"].astype(np.int64)
    if not np.isin(cols["source"], [int(s) for s in OutputSource]).all():
        raise RunDirectoryError(
            f"{path}: a source that is none of {[int(s) for s in OutputSource]}"
        )
    at = np.clip(steps(cols["t_ms"] / 1000.0, path), 0, k_last + 1)
    # the source in force at each step: the record's last row at or before it
    row_at = np.full(k_last + 2, -1, dtype=np.int64)
    np.maximum.at(row_at, at, np.arange(at.size))
    row = np.maximum.accumulate(row_at)[: k_last + 1]
    source = np.where(row >= 0, codes[np.maximum(row, 0)], int(OutputSource.NONE))
    other = np.flatnonzero(source == int(OutputSource.OTHER))
    if other.size:
        t = other[0] / physics_hz
        raise RunDirectoryError(
            f"{path}: from {t:.3f} s after the start vessel {vessel_id}'s autopilot set its "
            "actuators itself (navigation, or another sender's overrides); a replay follows "
            "its companion's setpoints"
        )
    # the companion's setpoints in force (``taking``): read as some force (COMPANION) or as
    # none (NEUTRAL: a command of zero, or the neutral ones it feeds while it does not drive)
    driven = source == int(OutputSource.COMPANION)
    taking = driven | (source == int(OutputSource.NEUTRAL))
    acted = acted[acted <= k_last]
    if np.any(~taking[acted]):
        t = acted[np.argmax(~taking[acted])] / physics_hz
        raise RunDirectoryError(
            f"{path}: a setpoint of vessel {vessel_id}'s companion at {t:.3f} s after the "
            "start did not act"
        )
    # a force from the setpoints only from a new one: never from one held
    resumed = np.flatnonzero(driven[1:] & ~driven[:-1]) + 1
    unasked = np.setdiff1d(resumed, acted)
    if unasked.size:
        t = unasked[0] / physics_hz
        raise RunDirectoryError(
            f"{path}: at {t:.3f} s after the start vessel {vessel_id}'s autopilot acted on a "
            "setpoint it had held, not on a new one"
        )
    released[1:] = taking[:-1] & ~taking[1:]
    return released


def _read_record(path: Path, columns: tuple[str, ...]) -> dict[str, npt.NDArray[np.float64]]:
    """An autopilot's record: its ``columns``, every value finite."""
    cols = read_timeseries(path)
    missing = [c for c in columns if c not in cols]
    if missing:
        raise RunDirectoryError(f"{path}: no column {', '.join(missing)}")
    for name in columns:
        if not np.isfinite(cols[name]).all():
            raise RunDirectoryError(f"{path}: a {name} that is not a number")
    return cols


@dataclass(frozen=True)
class SampleLogRecord:
    """A companion's sample log (``usvlink.companion.samplelog``), one entry per row."""

    t_s: npt.NDArray[np.float64]  # the samples' times
    leader_t_s: npt.NDArray[np.float64]  # their leader states' stamps (NaN: none)
    hold_s: npt.NDArray[np.float64]  # the holds assumed
    obstacles_used: npt.NDArray[np.int64]  # detections used (-1: no fresh report)
    first: npt.NDArray[np.bool_]  # a process's first sample
    torn_rows: int  # rows a killed process left torn (dropped)
    ahead_s: npt.NDArray[np.float64]  # how far ahead the own states were brought


def read_sample_log(path: Path) -> SampleLogRecord:
    """A companion's sample log, every process's rows in order."""
    header = ",".join(SAMPLE_LOG_COLUMNS)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise RunDirectoryError(f"{path}: no sample log to replay: {exc}") from exc
    lines = text.splitlines()
    torn = 0
    if lines and not text.endswith("\n"):
        lines.pop()  # the row a killed companion was writing
        torn += 1
    if not lines or lines[0] != header:
        raise RunDirectoryError(f"{path}: not a companion's sample log (no header row)")
    t, leader, hold, used, first, ahead = [], [], [], [], [], []
    starts = True
    for n, line in enumerate(lines[1:], 2):
        if line.endswith(header):  # the next process's (after a row its killed one tore)
            torn += line != header
            starts = True
            continue
        parts = line.split(",")
        try:
            if len(parts) != len(SAMPLE_LOG_COLUMNS):
                raise ValueError(f"{len(parts)} fields")
            t.append(float(parts[0]))
            leader.append(float(parts[1]) if parts[1] else math.nan)
            hold.append(float(parts[2]))
            used.append(int(parts[4]))
            ahead.append(float(parts[5]))
        except ValueError as exc:
            raise RunDirectoryError(f"{path}:{n}: not a sample row: {exc}") from exc
        first.append(starts)
        starts = False
    if np.any(np.diff(t) <= 0.0):
        raise RunDirectoryError(f"{path}: the samples' times do not increase")
    return SampleLogRecord(
        np.array(t),
        np.array(leader),
        np.array(hold),
        np.array(used, dtype=np.int64),
        np.array(first, dtype=np.bool_),
        torn,
        np.array(ahead),
    )
