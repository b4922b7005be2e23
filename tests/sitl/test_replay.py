"""``sitl offline --timing-from``: a paced networked run replayed offline on its own timing.

The records it reads (``samples-<id>.csv`` of each follower's companion, ``setpoints-<id>.csv``
and ``outputs-<id>.csv`` of each simulated autopilot) are judged like any input: a row off the
grid, a torn row and an output the offline loop cannot follow are named, and a restarted
companion starts its controller afresh. The end-to-end test is the claim itself: a fleet paced by
the wall clock of this machine, whatever its delays were, is the offline loop on them."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mavhelpers import ROOT, fleet_with_a_killed_companion, free_port_block
from offlinehelpers import assert_rows_are_offline

from sitl.autopilot.vehicle import OutputSource
from sitl.offline import NOT_SAMPLED, run_closed_loop
from sitl.replay import read_networked_timing, replay_world
from sitl.scenario import World, load_world
from sitl.synthetic import with_ports
from usvlink.companion.policy import Action, LinkPolicy, PolicyState, decide
from usvlink.companion.samplelog import SAMPLE_LOG_COLUMNS, SampleLog
from usvlink.errors import RunDirectoryError
from usvlink.rundir import (
    OUTPUT_LOG_COLUMNS,
    SETPOINT_LOG_COLUMNS,
    output_log_path,
    sample_log_path,
    setpoint_log_path,
)

SECONDS = 10.0


def small_world(case2_path: Path) -> World:
    return load_world(case2_path).variant({"scenario.duration_s": 1.0})


def write_run(
    run: Path,
    world: World,
    samples: dict[int, list[tuple[float, float | None, float]]],
    setpoints: dict[int, list[tuple[int, int]]],
    start_s: float = 1.0,
) -> None:
    """A networked run directory with only what a replay reads."""
    run.mkdir(parents=True, exist_ok=True)
    summary = {
        "mode": "sitl",
        "duration_s": world.fleet.duration_s,
        "summary_from_s": start_s,
        "autopilots": {"0": {"path_start_s": start_s + 0.002}},
    }
    (run / "summary.json").write_text(json.dumps(summary))
    for vid, rows in samples.items():
        with SampleLog(sample_log_path(run, vid)) as log:
            for t, leader, hold in rows:
                log.add(t, leader, hold, None, 0)
    for vid, pairs in setpoints.items():
        lines = [",".join(SETPOINT_LOG_COLUMNS)] + [f"{a},{b}" for a, b in pairs]
        setpoint_log_path(run, vid).write_text("\n".join(lines) + "\n")


def test_a_record_becomes_the_offline_schedule(tmp_path: Path, case2_path: Path) -> None:
    """Samples on the physics steps from the start, each with its leader state's step (one
    from before the start taken as the start's, and counted), its hold from there on, and its
    setpoint's delay; a sample without a setpoint never acts, a step without a sample is not
    sampled; a sample without a fresh obstacle report is counted."""
    world = small_world(case2_path)
    samples: dict[int, list[tuple[float, float | None, float]]] = {
        1: [(1.003, 0.998, 0.005), (1.008, 1.003, 0.005), (1.013, None, 0.04)],
        2: [(1.003, 1.004, 0.005)],  # a leader state from after the sample
        3: [],
    }
    setpoints = {1: [(1003, 1005), (1008, 1021)], 2: [(1003, 1003)]}
    write_run(tmp_path, world, samples, setpoints)
    timing = read_networked_timing(world, tmp_path)
    assert timing.grid_hz == world.sim.physics_rate_hz
    assert timing.path_start_s == pytest.approx(0.002)
    assert timing.leader_index[0, 3] == 0  # 0.998 is before the start: the start's state
    assert timing.leader_index[0, 8] == 3
    assert timing.leader_index[0, 13] == -1  # no leader state
    assert timing.leader_index[1, 3] == 4  # from after the sample (taken late)
    assert timing.notes == {"leader_state_from_before_the_start": 1}
    assert (timing.leader_index[2] == NOT_SAMPLED).all()
    assert timing.leader_index[0, 4] == NOT_SAMPLED
    assert list(timing.delays[0, [3, 8, 13]]) == [2, 13, -1]
    assert timing.delays[1, 3] == 0
    assert timing.hold_s[0, 12] == 0.005 and timing.hold_s[0, 13] == 0.04
    assert timing.hold_s[0, 500] == 0.04
    assert list(np.flatnonzero(timing.sampled)) == [0, 3, 8, 13]
    sample_log_path(tmp_path, 3).unlink()
    with SampleLog(sample_log_path(tmp_path, 3)) as log:  # vessel 3's, without obstacles
        log.add(1.02, 1.015, 0.005, None, -1)
    later = read_networked_timing(world, tmp_path)
    assert later.notes["no_fresh_obstacle_report"] == 1
    assert later.leader_index[2, 20] == 15


def test_a_sample_taken_late_waits_for_its_leader_state(tmp_path: Path, case2_path: Path) -> None:
    """Vessel 1's companion took its sample of 1.005 s late, with the leader's state of
    1.010 s, and its setpoint acted at 1.012 s: the offline loop computes that command when it
    has simulated 1.010 s, on vessel 1's own state of 1.005 s and the leader's of 1.010 s
    brought back 5 ms, and it acts from 1.012 s, not before."""
    from sitl.autopilot.channels import rover_applied
    from sitl.autopilot.telemetry import micros
    from sitl.offline import _seen, rover_channels
    from usvlink.control.build import follower_params
    from usvlink.control.formation import follower_step, initial_state
    from usvlink.control.prediction import predict_pose
    from usvlink.numeric import clip_symmetric

    world = small_world(case2_path).variant({"scenario.duration_s": 0.02})
    write_run(tmp_path, world, {1: [(1.005, 1.01, 0.005)], 2: [], 3: []}, {1: [(1005, 1012)]})
    world = replay_world(world, tmp_path)
    timing = read_networked_timing(world, tmp_path)
    r = run_closed_loop(world, replay=timing)
    fleet = world.fleet
    i, j = fleet.index_of(1), fleet.index_of(fleet.vessel(1).leader_id)
    own, lead = _seen(r.truth[1, i], True), _seen(r.truth[2, j], True)  # rows of 1.005, 1.010
    clock0 = fleet.companion.start_s
    age = micros(clock0 + 0.005) * 1e-6 - micros(clock0 + 0.010) * 1e-6
    _, out = follower_step(
        follower_params(fleet, 1),
        initial_state(),
        own,
        predict_pose(lead, age),
        world.obstacle_table(),
        micros(clock0 + 0.005) * 1e-6,
    )
    vessel = fleet.vessel(1)
    ch = rover_channels(world)
    want = rover_applied(
        clip_symmetric(out.surge_force_n, vessel.max_surge_force_n),
        clip_symmetric(out.yaw_moment_nm, vessel.max_yaw_moment_nm),
        vessel.max_surge_force_n, vessel.max_yaw_moment_nm,
        tuple(ch[0]), tuple(ch[1]), int(ch[2, 0]), bool(ch[2, 1]),
    )  # fmt: skip
    assert want != (0.0, 0.0)
    assert tuple(r.applied[2, i]) == (0.0, 0.0)  # 1.010 s: not yet
    assert tuple(r.applied[3, i]) == want  # 1.015 s: since 1.012 s


def write_outputs(run: Path, vessel_id: int, rows: list[tuple[int, OutputSource]]) -> None:
    """An autopilot's record of who set its actuators from which ms."""
    lines = [",".join(OUTPUT_LOG_COLUMNS)] + [f"{ms},{int(source)}" for ms, source in rows]
    output_log_path(run, vessel_id).write_text("\n".join(lines) + "\n")


def test_a_restarted_companion_starts_its_controller_afresh(
    tmp_path: Path, case2_path: Path
) -> None:
    """Each process's header row starts a controller: its first sample is marked, the torn
    row a killed one left before the next header is dropped and counted."""
    world = small_world(case2_path)
    write_run(tmp_path, world, {1: [(1.005, 1.0, 0.005), (1.01, 1.005, 0.005)], 2: [], 3: []}, {})
    path = sample_log_path(tmp_path, 1)
    path.write_text(path.read_text() + "1.015,1.0")  # killed while writing its row
    with SampleLog(path) as log:  # the second process
        log.add(1.5, 1.495, 0.005)
        log.add(1.505, 1.5, 0.005)
    timing = read_networked_timing(world, tmp_path)
    assert np.flatnonzero(timing.leader_index[0] != NOT_SAMPLED).tolist() == [5, 10, 500, 505]
    assert np.flatnonzero(timing.restarts[0]).tolist() == [5, 500]
    assert timing.followed == {"companion_restarts": 1, "torn_sample_rows": 1}
    assert not timing.restarts[1:].any()
    with SampleLog(path) as log:  # a third process whose clock went back: not one timeline
        log.add(1.2, 1.195, 0.005)
    with pytest.raises(RunDirectoryError, match="the samples' times do not increase"):
        read_networked_timing(world, tmp_path)


def test_the_autopilot_letting_go_of_the_setpoints_is_a_release(
    tmp_path: Path, case2_path: Path
) -> None:
    """Vessel 1's autopilot took its companion's setpoints from 1.005 s, then (its override
    expired, or a failsafe put it in HOLD) set nothing from 1.3 s until the next setpoint
    acted at 1.6 s: one release, at 1.3 s."""
    world = small_world(case2_path)
    samples = {1: [(1.005, 1.0, 0.005), (1.6, 1.595, 0.005)], 2: [], 3: []}
    write_run(tmp_path, world, samples, {1: [(1005, 1005), (1600, 1600)]})
    none, companion = OutputSource.NONE, OutputSource.COMPANION
    write_outputs(tmp_path, 1, [(0, none), (1005, companion), (1300, none), (1600, companion)])
    timing = read_networked_timing(world, tmp_path)
    assert np.flatnonzero(timing.releases[0]).tolist() == [300]
    assert timing.followed == {"releases": 1}
    assert not timing.releases[1:].any()


def test_neutral_setpoints_act_as_no_force(tmp_path: Path, case2_path: Path) -> None:
    """Vessel 1's companion fed neutral setpoints until its autopilot entered MANUAL at
    0.9 s, which read them as no throttle and no steering until the first formation setpoint
    acted at 1.005 s; a command of zero acted at 1.6 s, another command at 1.7 s, and at 1.8 s
    a failsafe's HOLD. Neither neutral stretch is a setpoint held or a release: only HOLD
    is."""
    world = small_world(case2_path)
    samples = {1: [(1.005, 1.0, 0.005), (1.6, 1.595, 0.005), (1.7, 1.695, 0.005)], 2: [], 3: []}
    write_run(tmp_path, world, samples, {1: [(1005, 1005), (1600, 1600), (1700, 1700)]})
    none, companion, neutral = OutputSource.NONE, OutputSource.COMPANION, OutputSource.NEUTRAL
    outputs = [
        (0, none), (900, neutral), (1005, companion), (1600, neutral), (1700, companion),
        (1800, none),
    ]  # fmt: skip
    write_outputs(tmp_path, 1, outputs)
    timing = read_networked_timing(world, tmp_path)
    assert np.flatnonzero(timing.releases[0]).tolist() == [800]


@pytest.mark.parametrize(
    ("outputs", "refused"),
    [
        # RTL, GUIDED or another sender's overrides: the autopilot set the actuators itself
        ([(1005, OutputSource.COMPANION), (1300, OutputSource.OTHER)], "set its actuators"),
        # a setpoint that arrived while the autopilot was not taking them
        ([(1005, OutputSource.COMPANION), (1300, OutputSource.NONE)], "did not act"),
        # the autopilot went back to a setpoint it had held (a mode change back to MANUAL)
        ([(1005, OutputSource.COMPANION), (1200, OutputSource.NONE),
          (1250, OutputSource.COMPANION)], "had held"),
    ],
)  # fmt: skip
def test_outputs_the_offline_loop_cannot_follow_are_named(
    tmp_path: Path, case2_path: Path, outputs: list[tuple[int, OutputSource]], refused: str
) -> None:
    world = small_world(case2_path)
    samples = {1: [(1.005, 1.0, 0.005), (1.4, 1.395, 0.005)], 2: [], 3: []}
    write_run(tmp_path, world, samples, {1: [(1005, 1005), (1400, 1400)]})
    write_outputs(tmp_path, 1, outputs)
    with pytest.raises(RunDirectoryError, match=rf"outputs-1\.csv: .*{refused}"):
        read_networked_timing(world, tmp_path)


@pytest.mark.parametrize(
    ("name", "text", "refused"),
    [
        ("outputs", "t_ms,source\n1005,7\n", "a source that is none of"),
        ("outputs", "t_ms,source\nnan,1\n", "a t_ms that is not a number"),
        ("outputs", "t_ms,who\n1005,1\n", "no column source"),
        ("setpoints", "sample_ms\n1005\n", "no column acted_ms"),
        ("setpoints", "sample_ms,acted_ms\n1005,x\n", "cannot read time series"),
    ],
)
def test_a_malformed_autopilot_record_is_named(
    tmp_path: Path, case2_path: Path, name: str, text: str, refused: str
) -> None:
    world = small_world(case2_path)
    write_run(tmp_path, world, {1: [(1.005, 1.0, 0.005)], 2: [], 3: []}, {1: [(1005, 1005)]})
    (tmp_path / f"{name}-1.csv").write_text(text)
    with pytest.raises(RunDirectoryError, match=rf"{name}-1\.csv: {refused}"):
        read_networked_timing(world, tmp_path)


def test_a_leader_state_at_its_age_limit_is_judged_as_the_companion_judges_it(
    tmp_path: Path, case2_path: Path
) -> None:
    """A leader state exactly ``leader_max_age_s`` old by the steps is fresh or not by its
    stamps on the autopilot's clock, in whole microseconds, as the companion's policy says:
    at 1.002 s the controller runs, at 1.003 s the float difference is past the limit and the
    command is zero (no command to hold yet)."""
    from sitl.autopilot.telemetry import micros

    world = load_world(case2_path).variant({"scenario.duration_s": 1.1})
    cc = world.fleet.companion
    policy = LinkPolicy(cc.leader_max_age_s, cc.hold_last_s, cc.obstacle_max_age_s)
    row = world.fleet.index_of(1)
    verdicts = []
    for ms in (1002, 1003):
        run = tmp_path / str(ms)
        t = micros(cc.start_s + ms / 1000) * 1e-6
        stamp = micros(cc.start_s + ms / 1000 - cc.leader_max_age_s) * 1e-6
        at_ms = round(t * 1000)  # the setpoint acts at once
        write_run(run, world, {1: [(t, stamp, 0.005)], 2: [], 3: []}, {1: [(at_ms, at_ms)]})
        fresh = decide(policy, PolicyState(), t, stamp, None).action == Action.CONTROL
        r = run_closed_loop(replay_world(world, run), replay=read_networked_timing(world, run))
        acted = r.applied[np.searchsorted(r.t_s, 1.005), row]
        assert bool(np.any(acted != 0.0)) == fresh, ms
        verdicts.append(fresh)
    assert verdicts == [True, False]


def test_a_stamp_off_the_physics_steps_is_named(tmp_path: Path, case2_path: Path) -> None:
    world = small_world(case2_path)
    write_run(tmp_path, world, {1: [(1.0035, 1.0, 0.005)], 2: [], 3: []}, {})
    off = r"samples-1\.csv: t = 1\.003500 s is off the physics steps"
    with pytest.raises(RunDirectoryError, match=off):
        read_networked_timing(world, tmp_path)


def test_a_torn_last_row_is_dropped_and_a_bad_one_named(tmp_path: Path, case2_path: Path) -> None:
    world = small_world(case2_path)
    write_run(tmp_path, world, {1: [(1.005, 1.0, 0.005)], 2: [], 3: []}, {})
    path = sample_log_path(tmp_path, 1)
    path.write_text(path.read_text() + "1.01,1.00")  # a killed companion's half row
    timing = read_networked_timing(world, tmp_path)
    assert np.flatnonzero(timing.leader_index[0] != NOT_SAMPLED).tolist() == [5]
    path.write_text(",".join(SAMPLE_LOG_COLUMNS) + "\n1.01,x,0.005,,0\n")
    with pytest.raises(RunDirectoryError, match=r"samples-1\.csv:2: not a sample row"):
        read_networked_timing(world, tmp_path)


def test_an_offline_run_is_not_replayed(tmp_path: Path, case2_path: Path) -> None:
    (tmp_path / "summary.json").write_text(json.dumps({"mode": "offline", "duration_s": 1.0}))
    with pytest.raises(RunDirectoryError, match="an offline run"):
        replay_world(small_world(case2_path), tmp_path)


@pytest.mark.realtime  # the wall clock's pacing is what is replayed
@pytest.mark.parametrize("name", ["paper_case2.toml", "realistic_case2.toml"])
def test_a_paced_fleet_is_the_offline_loop_on_its_own_timing(
    tmp_path: Path, case2_path: Path, name: str
) -> None:
    """The paper's Case 2, and the realistic one (ODOMETRY at 50 Hz, the leader's state over a
    10 Hz radio with latency, jitter and bursty loss), paced by the wall clock for 10 s, then
    ``sitl offline --timing-from`` it: every follower's pose, velocities and applied force and
    moment at every row are the networked run's, to the 9 digits the CSV keeps, whatever
    delays this machine gave it."""
    config = tmp_path / name
    source = case2_path.parent / name
    config.write_text(with_ports(source.read_text(), free_port_block(7)))
    out = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, "-m", "sitl", "fleet", str(config), "--headless",
         "--duration", str(SECONDS), "--out", str(out)],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    delays = json.loads((out / "summary.json").read_text())["actuation_delay_ms"]
    assert set(delays) == {"1", "2", "3"}
    world = replay_world(load_world(config), out)
    timing = read_networked_timing(world, out)
    assert "leader_state_from_after_the_sample" not in timing.notes
    assert_rows_are_offline(world, run_closed_loop(world, replay=timing), out, applied_lag=0)


@pytest.mark.realtime  # the wall clock's pacing, and a real kill -9, are what is replayed
def test_a_fleet_whose_companion_was_killed_and_restarted_is_the_offline_loop_on_its_timing(
    tmp_path: Path, case2_path: Path
) -> None:
    """The paper's Case 2 paced by the wall clock; vessel 2's companion is killed 3 s into the
    formation and the launcher starts another. Meanwhile vessel 2's autopilot acts on the last
    setpoint until its override expires (``RC_OVERRIDE_TIME``, 0.2 s here), then on none, and
    vessel 3 loses its leader's state. The offline loop on the run's own timing,
    with vessel 2's controller started afresh at the new process's first sample and its
    commands zero from the step its autopilot stopped acting on them, is the networked run at
    every row, to the 9 digits the CSV keeps."""
    # an override that lives 0.2 s (the fleet's file: 1 s) has expired before any new
    # companion can start, so the autopilot lets go of the old one's setpoints in every run
    source = tmp_path / "short_override.toml"
    source.write_text(
        case2_path.read_text().replace(
            'rc_input = "on_arrival"',
            'rc_input = "on_arrival"\nparams = { RC_OVERRIDE_TIME = 0.2 }',
        )
    )
    config, out, _ = fleet_with_a_killed_companion(tmp_path, source, 2, 16)
    s = json.loads((out / "summary.json").read_text())
    assert [e["returncode"] for e in s["companions"]["2"]["exits"]] == [-signal.SIGKILL]
    assert s["companions"]["2"]["starts"] == 2
    world = replay_world(load_world(config), out)
    timing = read_networked_timing(world, out)
    assert timing.followed["companion_restarts"] == 1 and timing.followed["releases"] == 1
    assert timing.restarts[1].sum() == 2  # vessel 2's two processes
    assert timing.releases[1].sum() == 1  # its autopilot let go of the first one's setpoints
    assert_rows_are_offline(world, run_closed_loop(world, replay=timing), out, applied_lag=0)
