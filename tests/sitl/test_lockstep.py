"""``sitl fleet --lockstep``: the fleet on one clock with its companions, whatever the machine
does meanwhile: the same run twice, to the byte; the offline loop's distances; a companion
that dies does not stop the others."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import threading
from pathlib import Path
from typing import Any

import pytest
from mavhelpers import ROOT, free_port_block, kill_companion_in_formation, until
from offlinehelpers import assert_rows_are_offline
from pymavlink import mavutil

from sitl.offline import run_closed_loop
from sitl.scenario import load_world
from sitl.summary import WALL_CLOCK, reproducible
from sitl.synthetic import with_ports
from usvlink.mavlink.codec import MAV

SECONDS = 10.0
VESSEL_FILES = ("vessel-0.csv", "vessel-1.csv", "vessel-2.csv", "vessel-3.csv")


def lockstep_fleet(config: Path, out: Path, *args: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "sitl", "fleet", str(config), "--headless", "--lockstep",
         *args, "--out", str(out)],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip


def case2_config(tmp: Path, case2_path: Path, extra: str = "") -> tuple[Path, int]:
    base = free_port_block(7)
    config = tmp / "case2.toml"
    text = with_ports(case2_path.read_text(), base)
    config.write_text(text.replace("[sim]\n", f"[sim]\n{extra}", 1))
    return config, base


def with_lockstep_timing(world: Any) -> Any:
    """``world`` offline with the lockstep loop's timing: the leader's state one sample old,
    control from the sample after the start, the command path as Rover reads it, what
    ODOMETRY carries, for ``SECONDS``."""
    period_s = 1.0 / world.control_rate_hz
    return world.variant(
        {
            "scenario.duration_s": SECONDS,
            "sim.offline.leader_age_s": period_s,
            "sim.offline.engage_s": period_s,
            "sim.offline.quantise_commands": True,
            "sim.offline.float32_telemetry": True,
        }
    )


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory: pytest.TempPathFactory, case2_path: Path) -> list[Path]:
    """The paper's Case 2 in lockstep twice, one after the other, on the same ports."""
    tmp = tmp_path_factory.mktemp("lockstep")
    config, _ = case2_config(tmp, case2_path)
    outs = []
    for k in range(2):
        out = tmp / f"run{k}"
        proc = lockstep_fleet(config, out, "--duration", str(SECONDS))
        _, err = proc.communicate(timeout=300)
        assert proc.returncode == 0, err
        outs.append(out)
    return outs


def differences(a: Any, b: Any, path: str = "") -> list[str]:
    """Where two JSON values differ, as paths."""
    if isinstance(a, dict) and isinstance(b, dict):
        return [
            d
            for k in sorted(set(a) | set(b))
            for d in differences(a.get(k), b.get(k), f"{path}/{k}")
        ]
    return [] if a == b else [f"{path}: {a!r} != {b!r}"[:200]]


def summary_of(out: Path) -> dict[str, Any]:
    s: dict[str, Any] = json.loads((out / "summary.json").read_text())
    return s


def test_two_lockstep_runs_are_byte_identical(two_runs: list[Path]) -> None:
    a, b = two_runs
    for name in VESSEL_FILES:
        assert digest(a / name) == digest(b / name), name
    sa, sb = summary_of(a), summary_of(b)
    canon = [json.dumps(reproducible(s), sort_keys=True).encode() for s in (sa, sb)]
    if hashlib.sha256(canon[0]).digest() != hashlib.sha256(canon[1]).digest():
        pytest.fail(f"the summaries differ at {differences(reproducible(sa), reproducible(sb))}")
    for s in (sa, sb):
        assert s["constraints_held"] is True
        assert s["lockstep"]["timeouts"] == {} and s["lockstep"]["missed_answers"] == {}
        assert s[WALL_CLOCK]["wall_time_s"] > 0.0  # what may differ, kept in one place


def test_lockstep_is_the_offline_loop_sample_for_sample(
    two_runs: list[Path], case2_path: Path
) -> None:
    """Offline with the lockstep loop's timing (the leader's state one sample old, control from
    the sample after the start, what ODOMETRY carries, Rover's reading of the setpoints, which
    act at their sample): every follower's pose, velocities and applied force and moment at
    every sample are the networked run's, to the 9 digits the CSV keeps. Any input the offline
    loop models differently shows here; it did, for a truncated microsecond stamp, the float32
    yaw, a last-bit steering product and a sample that slipped a physics step."""
    world = load_world(case2_path)
    world = with_lockstep_timing(world)
    # a networked row's force acted over the sample before it; an offline row's, after it
    assert_rows_are_offline(world, run_closed_loop(world), two_runs[0], applied_lag=1)


def test_lockstep_at_an_off_grid_loop_is_the_offline_loop(tmp_path: Path, case2_path: Path) -> None:
    """SCHED_LOOP_RATE 300 and ODOMETRY at 200 Hz: the autopilots send on 3.333 ms loop ticks,
    which the simulator reaches at the next 1 ms physics step, so the samples come 3 and 7 ms
    apart, and the pattern drifts with the ticks' whole microseconds. ``sitl offline`` then
    samples on the physics steps, starts the leader at its first sample after the start, and
    follows the companions' judgement of their hold, which changes within the first 10 s, and
    the outer gains each hold takes under ``outer_gain_per_sample_max``:
    every follower's pose, velocities and applied force and moment at every logged row are the
    networked run's, to the 9 digits the CSV keeps."""
    from sitl.offline import held_params
    from usvlink.control.build import follower_params

    config, _ = case2_config(tmp_path, case2_path)
    config.write_text(config.read_text() + "\n[sim.autopilot.params]\nSCHED_LOOP_RATE = 300\n")
    # the paper's outer gains correct 1.0 of their error per 5 ms sample: capped at 1.1, they
    # are scaled for the 6 and 7 ms holds, each its own way, in the companions and offline
    config.write_text(
        config.read_text().replace(
            "[controller]\n", "[controller]\nouter_gain_per_sample_max = 1.1\n", 1
        )
    )
    out = tmp_path / "run"
    proc = lockstep_fleet(config, out, "--duration", str(SECONDS))
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err

    world = load_world(config).variant(
        {
            "scenario.duration_s": SECONDS,
            "sim.offline.leader_age_s": 0.001,  # the sample before: 3 or 7 ms
            "sim.offline.engage_s": 0.005,  # MANUAL asked at 4 ms, controlled from 7 ms
            "sim.offline.quantise_commands": True,
            "sim.offline.float32_telemetry": True,
        }
    )
    assert world.offline_grid_hz == world.sim.physics_rate_hz
    params = tuple(follower_params(world.fleet, v.id) for v in world.fleet.followers)
    holds = held_params(world, params, round(SECONDS * world.offline_grid_hz))
    assert len(holds) > 1 and {q[0].sample_period_s for _, q in holds} == {0.006, 0.007}
    k1 = world.fleet.vessel(1).follower.gains.k_distance  # type: ignore[union-attr]
    scaled = {q[0].sample_period_s: q[0].k_distance / k1 for _, q in holds}
    assert params[0].k_distance == k1
    assert scaled[0.006] == pytest.approx(1.1 / 1.2) and scaled[0.007] == pytest.approx(1.1 / 1.4)
    # the rows fall between samples: both show the command of the sample before
    assert_rows_are_offline(world, run_closed_loop(world), out, applied_lag=0)
    for f in world.fleet.followers:
        hold_ms = summary_of(out)["controllers"][str(f.id)]["command_hold_ms"]
        assert hold_ms == pytest.approx(holds[-1][1][0].sample_period_s * 1e3)


def test_lockstep_with_rover_reading_its_setpoints_at_50_hz_is_the_offline_loop(
    tmp_path: Path, case2_path: Path
) -> None:
    """The paper's Case 2 with the autopilots reading their setpoints as Rover does
    (``Rover::read_radio`` every 20 ms on the 400 Hz loop, ``rc_input = "scheduled"``): of
    each four 200 Hz setpoints only the last before a read acts, from that read. The offline
    loop acting on each command from the read after its sample is the networked run at every
    logged row, to the 9 digits the CSV keeps; and the reads are what the autopilots did:
    three of four setpoints never read."""
    config, _ = case2_config(tmp_path, case2_path)
    config.write_text(
        config.read_text().replace('rc_input = "on_arrival"', 'rc_input = "scheduled"', 1)
    )
    out = tmp_path / "run"
    proc = lockstep_fleet(config, out, "--duration", str(SECONDS))
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    world = load_world(config)
    assert world.autopilot.rc_input == "scheduled"
    world = with_lockstep_timing(world)
    assert_rows_are_offline(world, run_closed_loop(world), out, applied_lag=0)
    for vid in ("1", "2", "3"):
        counters = summary_of(out)["autopilots"][vid]["counters"]
        setpoints = counters["setpoints"]
        assert setpoints > 0.9 * SECONDS * 200
        assert counters["setpoints_unread"] / setpoints == pytest.approx(0.75, abs=0.01)
        # and every neutral setpoint of the companion's feed before it drove (20 Hz)
        fed = counters["setpoints_not_manual"]
        assert 0 < fed < 40
        assert counters["rc_reads"] == pytest.approx(setpoints / 4 + fed, abs=2)


def test_every_lockstep_step_is_a_sample(two_runs: list[Path], case2_path: Path) -> None:
    """Time moves a control period at a time: no step between samples (a telemetry schedule
    that slipped a physics step, or a stream a repeated request shifted, would add them)."""
    s = summary_of(two_runs[0])
    rate_hz = load_world(case2_path).fleet.controller.control_rate_hz
    simulated_s = float(s["summary_from_s"]) + float(s["duration_s"])
    assert abs(s["lockstep"]["events"] - round(simulated_s * rate_hz)) <= 1, s["lockstep"]


def test_a_companion_link_carries_what_the_companion_reads(two_runs: list[Path]) -> None:
    """The companion stops its port's stream groups (REQUEST_DATA_STREAM, all, stop) before it
    asks for ODOMETRY: after that, the autopilot sends it no ATTITUDE, position or VFR_HUD,
    only ODOMETRY, HEARTBEAT and what it asked for by name."""
    log = mavutil.mavlink_connection(str(two_runs[0] / "vessel-1.tlog"))
    stopped = False
    after: dict[str, int] = {}
    while (m := log.recv_match()) is not None:
        kind = m.get_type()
        if kind == "REQUEST_DATA_STREAM" and m.get_srcSystem() != 2:
            assert m.req_stream_id == MAV.MAV_DATA_STREAM_ALL and m.start_stop == 0
            stopped = True
        elif stopped and m.get_srcSystem() == 2:  # the autopilot's own frames
            after[kind] = after.get(kind, 0) + 1
    assert stopped
    assert after.get("ODOMETRY", 0) > 1000 and after.get("HEARTBEAT", 0) >= 5, after
    streamed = {"ATTITUDE", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", "VFR_HUD", "SYS_STATUS"}
    assert not streamed & set(after), after


def test_a_killed_companion_does_not_freeze_lockstep(tmp_path: Path, case2_path: Path) -> None:
    """kill -9 of vessel 3's companion mid-run: time moves on for the others, the samples it
    no longer answers are counted, its autopilot fails safe and the summary says so."""
    config, base = case2_config(tmp_path, case2_path)
    out = tmp_path / "run"
    fleet = lockstep_fleet(config, out, "--duration", "12")
    err = kill_companion_in_formation(fleet, config, base + 5, 3)
    assert fleet.returncode == 0, err
    s = summary_of(out)
    assert s["duration_s"] == pytest.approx(12.0, abs=0.01)  # it ran to its end
    missed = s["lockstep"]["missed_answers"]
    assert set(missed) == {"3"} and missed["3"] > 100  # every sample after its death
    (span,) = s["uncontrolled"]
    assert span["vessel"] == 3 and span["to_s"] is None
    assert s["all_vessels_controlled"] is False
    # without setpoints, Rover's override lapses: its throttle failsafe or a stop
    counters = s["autopilots"]["3"]["counters"]
    assert counters.get("failsafe", 0) >= 1 or counters.get("overrides_expired", 0) >= 1, counters


def test_a_silent_companion_is_waited_for_no_longer_than_the_timeout(
    tmp_path: Path, case2_path: Path
) -> None:
    """SIGSTOP of vessel 3's companion mid-run: it is still on the bus (its liveliness token
    lives) but answers nothing. Each sample then waits the lockstep timeout for it, counted,
    and time moves on; after SIGCONT it answers again, and the run ends as planned."""
    from usvlink.bus import keys
    from usvlink.bus.codec import decode_diag
    from usvlink.bus.session import BusConfig, open_session

    config, base = case2_config(tmp_path, case2_path)
    out = tmp_path / "run"
    fleet = lockstep_fleet(config, out, "--duration", "8")
    lines: list[str] = []
    assert fleet.stderr is not None
    reader = threading.Thread(target=lambda: lines.extend(fleet.stderr or []), daemon=True)
    reader.start()
    started: list[float] = []

    def on_diag(sample: Any) -> None:
        d = decode_diag(sample.payload.to_bytes())
        if d.get("started"):
            started.append(d["t_s"])

    session = open_session(BusConfig(connect=(f"tcp/127.0.0.1:{base + 5}",)))
    sub = session.declare_subscriber(keys.diag(3), on_diag)
    pid = None
    try:
        until(lambda: bool(started) and started[-1] > 2.0, 90.0, "vessel 3 started")
        pids = subprocess.run(
            ["pgrep", "-f", f"{config} --vessel 3"], capture_output=True, text=True, check=True
        ).stdout.split()
        assert len(pids) == 1
        pid = int(pids[0])
        os.kill(pid, signal.SIGSTOP)
        until(
            lambda: any("no answer from [3]" in line for line in lines),
            30.0,
            "the simulator giving up on the silent companion for a sample",
        )
        os.kill(pid, signal.SIGCONT)
        pid = None
        assert fleet.wait(timeout=120) == 0
    finally:
        if pid is not None:
            os.kill(pid, signal.SIGCONT)
        sub.undeclare()
        session.close()
        if fleet.poll() is None:
            fleet.kill()
    reader.join(timeout=10)
    s = summary_of(out)
    assert s["duration_s"] == pytest.approx(8.0, abs=0.01)
    ls = s["lockstep"]
    assert set(ls["timeouts"]) == {"3"} and ls["timeouts"]["3"] >= 1
    # a sample given up on is a missed answer; the companion answered again after SIGCONT
    assert set(ls["missed_answers"]) == {"3"}
    assert ls["missed_answers"]["3"] == ls["timeouts"]["3"]
    assert ls["missed_answers"]["3"] < 100
    assert s["controllers"]["3"]["final"] is True
