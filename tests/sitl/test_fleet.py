"""``sitl fleet --headless``: the whole paper fleet, as separate processes, end to end."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
import pytest
from dashhelpers import unlabelled_axes
from mavhelpers import ROOT, fleet_with_a_killed_companion, free_port_block
from offlinehelpers import assert_rows_are_offline
from pymavlink import mavutil

from sitl.offline import run_closed_loop
from sitl.replay import read_networked_timing, replay_world
from sitl.scenario import load_world
from sitl.synthetic import with_ports
from usvlink.companion.judge import MAX_SPEED_MPS, MAX_YAW_RATE_RADPS
from usvlink.companion.readback import READBACK_RATE_HZ
from usvlink.report.figures import FIGURE_NAMES, build_figures, write_report
from usvlink.rundir import read_timeseries


def headless_fleet(config: Path, out: Path, *args: str) -> dict[str, Any]:
    """``sitl fleet CONFIG --headless ARGS --out OUT`` to its end; its summary."""
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "sitl",
            "fleet",
            str(config),
            "--headless",
            *args,
            "--out",
            str(out),
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    summary: dict[str, Any] = json.loads((out / "summary.json").read_text())
    return summary


#: vessel 1's and vessel 2's initial states in the paper's Case 2, where each one's boot time
#: goes (``[vessel.sim] booted_before_s``)
VESSEL_1_SIM = "initial = { x_m = 0.0, y_m = -5.0, psi_rad = 0.0 } }"
VESSEL_2_SIM = "initial = { x_m = 0.0, y_m = 5.0, psi_rad = 0.0 } }"


@pytest.mark.realtime  # a paced run: lockstep takes the telemetry clock for the simulator's
def test_autopilots_that_booted_apart_keep_the_formation(tmp_path: Path, case2_path: Path) -> None:
    """Vessel 1's autopilot booted 73.2 s and vessel 2's (vessel 3's leader) 600 s before the
    run, the leader's and vessel 3's at its start: four telemetry clocks that disagree by
    minutes, as on a real fleet. The stamps on the bus are UTC, each companion converts with
    its autopilot's SYSTEM_TIME, and every follower takes its leader's state at its real age."""
    base = free_port_block(7)
    text = with_ports(case2_path.read_text(), base)
    assert text.count(VESSEL_1_SIM) == 1 and text.count(VESSEL_2_SIM) == 1
    text = text.replace(VESSEL_1_SIM, VESSEL_1_SIM[:-1] + ", booted_before_s = 73.2 }")
    text = text.replace(VESSEL_2_SIM, VESSEL_2_SIM[:-1] + ", booted_before_s = 600.0 }")
    config = tmp_path / "booted.toml"
    config.write_text(text)
    out = tmp_path / "run"
    s = headless_fleet(config, out, "--duration", "15")
    assert s["constraints_held"] is True, s["violations"]
    assert s["all_vessels_controlled"] is True
    for vid in ("1", "2", "3"):
        c = s["controllers"][vid]
        assert c["link"] == "OK", c
        # with the boot clocks' difference every state would be refused (too old on vessel 1,
        # from the future on vessel 3) and none used; load can make a few late or early
        rejected = c.get("rejected", {})
        assert rejected.get("future_stamp", 0) + rejected.get("too_old", 0) < 100, c
        ages = s["leader_age_used_ms"][vid]
        assert ages is not None and ages["samples"] > 1500, ages  # of 3000 at 200 Hz
        assert ages["max"] <= 250.0, ages  # leader_max_age_s: not the boot clocks' minutes
    # each autopilot's own clock: vessel 2's ODOMETRY reads 600 s more than vessel 0's
    first: dict[int, float] = {}
    for vid in (0, 2):
        log = mavutil.mavlink_connection(str(out / f"vessel-{vid}.tlog"))
        m = log.recv_match(type="ODOMETRY")
        assert m is not None
        first[vid] = m.time_usec * 1e-6
    assert 599.0 < first[2] - first[0] < 601.0


@pytest.mark.realtime  # the wall clock's pacing itself is under test
def test_short_paper_fleet_run_keeps_its_formation(tmp_path: Path, case2_path: Path) -> None:
    base = free_port_block(7)
    config = tmp_path / "case2.toml"
    config.write_text(with_ports(case2_path.read_text(), base))
    out = tmp_path / "run"
    # at the wall clock's own pace: a speed-up of 2 doubles every wall-clock latency in
    # simulated time, and the paper's tuning at 200 Hz limit-cycles from about 3 ms of
    # actuation delay (docs/controller.md, "Actuation delay"), which a loaded 2-core machine
    # then reaches
    s = headless_fleet(config, out, "--duration", "30")
    assert s["mode"] == "sitl"
    assert s["duration_s"] >= 29.9
    assert s["constraints_held"] is True, s["violations"]
    # the first 30 s of the paper's run: every pair inside its bounds, pair 2-0 converged
    assert s["pairs"]["2-0"]["final_distance_error_m"] < 0.2, s["pairs"]["2-0"]
    assert s["pairs"]["3-2"]["min_distance_m"] > 3.0
    # wall-clock pacing: on a loaded machine the simulator may skip ahead; it must say so
    assert isinstance(s["wall_clock"]["lag_events"], int) and s["wall_clock"]["lag_events"] >= 0
    for vid in range(4):
        c = s["controllers"][str(vid)]
        assert c["bad_payloads"] == 0
        # nothing a real run sends looks forged (late or early stamps can happen under load);
        # a neighbour's state refused as implausible only if one really moved so (truth)
        rejected = set(c.get("rejected", {}))
        assert not {"non_finite", "wrong_sender"} & rejected, c
        if "implausible" in rejected:
            fastest = 0.0
            for other in range(4):
                truth = read_timeseries(out / f"vessel-{other}.csv")
                fastest = max(
                    fastest,
                    float(np.abs(truth["r_radps"]).max()) / MAX_YAW_RATE_RADPS,
                    float(np.hypot(truth["u_mps"], truth["v_mps"]).max()) / MAX_SPEED_MPS,
                )
            assert fastest > 1.0, c
        log = mavutil.mavlink_connection(str(out / f"vessel-{vid}.tlog"))
        kinds = set()
        while (m := log.recv_match()) is not None:
            kinds.add(m.get_type())
        assert {"HEARTBEAT", "ODOMETRY", "COMMAND_LONG", "COMMAND_ACK"} <= kinds, vid
        if vid:
            assert "MANUAL_CONTROL" in kinds
            assert s["controllers"][str(vid)]["link"] == "OK"
    # 6000 at 200 Hz; fewer on a loaded machine
    assert s["wall_clock"]["loop_latency"]["1"]["samples"] > 4000
    # the report draws a networked run's figures as an offline run's (formation errors from the
    # companions' diagnostics) and adds the link figure; every axis labelled
    written = {p.stem for p in write_report(out)}
    assert written == set(FIGURE_NAMES)
    figures = build_figures(out)
    try:
        for name, fig in figures:
            assert not unlabelled_axes(fig), (name, unlabelled_axes(fig))
    finally:
        for _, fig in figures:
            plt.close(fig)


@pytest.mark.realtime  # the companions measure their own delays on the wall clock
def test_companions_that_bring_their_state_ahead_say_how_far_and_are_replayed(
    tmp_path: Path, case2_path: Path
) -> None:
    """``[companion] predict_own``: each follower brings its own state to the instant its
    command will act, over the delay it measures (its own time to the send, at the clocks'
    rate) and ``unseen_delay_s``; it reports the delays (``own_ahead_ms``), logs each with its
    sample, and the offline loop replays the run over them (``sitl offline --timing-from``)."""
    base = free_port_block(7)
    text = with_ports(case2_path.read_text(), base)
    config = tmp_path / "ahead.toml"
    config.write_text(text + "\n[companion]\npredict_own = true\nunseen_delay_s = 0.0005\n")
    out = tmp_path / "run"
    s = headless_fleet(config, out, "--duration", "10")
    assert s["constraints_held"] is True, s["violations"]
    for vid in ("1", "2", "3"):
        ahead = s["controllers"][vid]["own_ahead_ms"]
        assert ahead is not None and ahead["samples"] > 1000, ahead  # of 2000 at 200 Hz
        # at least the unseen share, at most the cap of 4 samples (20 ms at 200 Hz)
        assert 0.0 <= ahead["p50"] <= 10.0 and ahead["max"] <= 20.0 + 1e-9, ahead
        rows = (out / f"samples-{vid}.csv").read_text().splitlines()
        assert rows[0].endswith(",ahead_s")
        values = [float(r.rsplit(",", 1)[1]) for r in rows[1:]]
        assert sum(v >= 0.0005 for v in values) > 1000
    # the replay brings each state as far ahead, under the commands as the companion kept
    # them: the networked run's rows, to the digits the CSV keeps
    world = replay_world(load_world(config), out)
    timing = read_networked_timing(world, out)
    assert timing.followed["own_state_brought_ahead"] > 3000
    assert_rows_are_offline(world, run_closed_loop(world, replay=timing), out, applied_lag=0)


def test_a_killed_companion_is_reported_and_restarted(tmp_path: Path, case2_path: Path) -> None:
    """kill -9 of a follower's companion in lockstep: the launcher notices, restarts it (the
    scenario says so), simulated time moves on without it meanwhile, the new companion answers
    again, and the summary says the vessel went uncontrolled, and for how long."""
    _, out, err = fleet_with_a_killed_companion(tmp_path, case2_path, 3, 14, "--lockstep")
    s = json.loads((out / "summary.json").read_text())
    exits = s["companions"]["3"]["exits"]
    assert [e["returncode"] for e in exits] == [-signal.SIGKILL]
    assert s["companions"]["3"]["starts"] == 2
    (span,) = s["uncontrolled"]
    assert span["vessel"] == 3 and span["to_s"] is not None and span["to_s"] > span["from_s"]
    assert s["all_vessels_controlled"] is False
    assert s["verdict"] != "held"
    assert any("uncontrolled" in v for v in s["violations"])
    assert "vessel 3: companion exited" in err
    # lockstep went on without the dead one and took the new one in: its missed samples are
    # counted, and it answered to the end (time was never held for a companion that was gone)
    assert s["duration_s"] == pytest.approx(14.0, abs=0.01)
    assert s["lockstep"]["missed_answers"].get("3", 0) >= 1
    assert set(s["lockstep"]["missed_answers"]) <= {"3"}
    assert s["controllers"]["3"]["samples"] > 0


def test_a_dead_companions_thrust_stops_at_the_radio_failsafe(
    tmp_path: Path, case2_path: Path
) -> None:
    """kill -9 of vessel 1's companion in lockstep, not restarted. Its setpoints were the
    boat's RC input (``FS_THR_ENABLE 1``, the fleet's file): the autopilot keeps the last
    reading until it has read no new one for ``RC_FS_TIMEOUT`` (1 s), then MANUAL takes none
    (the thrust stops) and ``FS_TIMEOUT`` (1.5 s) later it fails safe to HOLD. The summary
    says when the thrusters stopped, from the simulator's record. The autopilots read as
    Rover reads (``rc_input = "scheduled"``): without the radio failsafe the last setpoint
    would drive on until the GCS failsafe's HOLD, 3.5 s after it."""
    source = tmp_path / "rover_reads.toml"
    source.write_text(
        case2_path.read_text().replace('rc_input = "on_arrival"', 'rc_input = "scheduled"', 1)
    )
    _, out, _ = fleet_with_a_killed_companion(tmp_path, source, 1, 10, "--lockstep", restart=False)
    s = json.loads((out / "summary.json").read_text())
    (span,) = s["uncontrolled"]
    assert span["vessel"] == 1 and span["to_s"] is None
    boot, lost = s["autopilots"]["1"]["radio_failsafe"]
    # from boot until its companion's first (neutral) setpoint was read, before the start
    assert boot["last_input_s"] is None and boot["to_s"] is not None and boot["to_s"] < 0.0
    # the last setpoint came before the launcher saw the exit, and was read at most one
    # 50 Hz read later
    assert lost["to_s"] is None and lost["last_input_s"] <= span["from_s"] + 0.02
    # on the first 50 Hz read more than RC_FS_TIMEOUT after it (Rover::radio_failsafe_check)
    assert lost["from_s"] - lost["last_input_s"] == pytest.approx(1.02, abs=1e-6)
    series = read_timeseries(out / "vessel-1.csv")
    t = series["t_s"] - s["summary_from_s"]  # the record from boot, the summary from the start
    force = np.abs(series["tau_u_n"]) + np.abs(series["tau_r_nm"])
    before = (t >= lost["last_input_s"] - 1.0) & (t < lost["last_input_s"])
    assert force[before].any()  # its companion was driving it
    assert span["thrust_until_s"] is not None
    assert span["thrust_until_s"] <= lost["from_s"] + 0.03  # the record's next row
    assert not force[t >= lost["from_s"] + 0.03].any()
    hold = t[(series["mode"] == 4) & (t > 0.0)]
    # on the first read more than FS_TIMEOUT after the condition began: the next row shows it
    assert hold.size and lost["from_s"] + 1.52 - 1e-6 <= hold[0] <= lost["from_s"] + 1.52 + 0.03
    assert s["autopilots"]["1"]["final_mode"] == "HOLD"
    assert s["autopilots"]["1"]["counters"]["failsafe"] == 1
    assert any("its thrusters stopped at" in v for v in s["violations"])
    # the others' companions fed their autopilots all along: no radio failsafe after boot
    for vid in ("0", "2", "3"):
        assert len(s["autopilots"][vid]["radio_failsafe"]) == 1, vid
    assert s["controllers"]["0"]["neutral_setpoints"] > 10 * 15  # the leader's, at 20 Hz


def test_a_realistic_fleet_over_a_lossy_delayed_radio(tmp_path: Path) -> None:
    """configs/realistic_case2.toml networked for 40 s in lockstep: 50 Hz telemetry, the
    leader's state at 10 Hz over 100 ms +- 30 ms with 20 % bursty loss; the radio's counts and
    the ages of the leader states used say the conditions were there, and the formation holds."""
    base = free_port_block(7)
    config = tmp_path / "realistic.toml"
    config.write_text(with_ports((ROOT / "configs" / "realistic_case2.toml").read_text(), base))
    s = headless_fleet(config, tmp_path / "run", "--duration", "40", "--lockstep")
    assert s["lockstep"]["missed_answers"] == {} and s["lockstep"]["timeouts"] == {}
    assert s["constraints_held"] is True, s["violations"]
    link = s["radio"]["links"]["0->1"]
    sent = link["delivered"] + link["lost"]
    assert 40 * 10 * 0.9 < sent < 41 * 10 * 1.1  # 10 Hz broadcasts, not 50
    assert 0.1 < link["lost"] / sent < 0.3  # 20 % (bursts make it wander)
    assert s["radio"]["not_broadcast"] > 0
    for vid in ("1", "2", "3"):
        ages = s["controllers"][vid]["leader_age_used_ms"]
        assert 100.0 <= ages["p50"] <= 300.0, ages  # latency 100 ms + half a broadcast period
        assert ages["max"] <= 3000.0 + 1e-6  # never older than the age limit
        assert s["controllers"][vid]["telemetry_rate_hz"] == pytest.approx(50.0, rel=1e-6)
        # the simulated delay from each sample to the physics step its setpoint acts on
        delay = s["actuation_delay_ms"][vid]
        assert sum(delay["count_by_ms"].values()) > 0.9 * 40 * 50
        assert 0.0 <= delay["p50"] <= 10.0 and delay["p50"] <= delay["p99"] <= delay["max"]
    for vid in ("0", "1", "2", "3"):
        # Rover read the setpoints: every RC_CHANNELS judged showed one of them
        rb = s["controllers"][vid]["rc_readback"]
        assert rb["matched"] > 0.8 * 40 * READBACK_RATE_HZ, (vid, rb)
        assert rb["foreign"] == 0 and rb["warnings"] == 0, (vid, rb)


def test_a_companion_whose_setpoints_the_autopilot_drops_says_so(tmp_path: Path) -> None:
    """The autopilots take setpoints from system id 250 only (``MAV_GCS_SYSID``), and hear
    everyone else (``MAV_OPTIONS 0``): each companion (255) arms its boat and asks for MANUAL,
    which are taken, but its setpoints are dropped. Its RC_CHANNELS read back shows channels
    that read nothing: the parameter finding names the cause, and, from the channels, the
    followers warn that their setpoints are not read."""
    base = free_port_block(7)
    config = tmp_path / "realistic.toml"
    text = with_ports((ROOT / "configs" / "realistic_case2.toml").read_text(), base)
    params = "MAV_GCS_SYSID = 250, MAV_GCS_SYSID_HI = 0, MAV_OPTIONS = 0, FS_THR_ENABLE = 0"
    config.write_text(text + f"\n[sim.autopilot]\nparams = {{ {params} }}\n")
    s = headless_fleet(config, tmp_path / "run", "--duration", "4", "--lockstep")
    for vid in ("1", "2", "3"):
        c = s["controllers"][vid]
        rb = c["rc_readback"]
        assert rb["matched"] == 0 and rb["foreign"] > 10, (vid, rb)
        assert rb["last_foreign_pwm"] == [0, 0] and rb["warnings"] == 1, (vid, rb)
        assert any(f.startswith("MAV_GCS_SYSID 250") for f in c["autopilot_param_findings"])
        assert s["autopilots"][vid]["counters"]["dropped_not_gcs_setpoint"] > 0
    assert s["controllers"]["0"]["rc_readback"]["warnings"] == 0  # the leader drives in AUTO


def test_a_rover_left_at_its_default_loop_rate_streams_slower_and_the_companion_says_so(
    tmp_path: Path,
) -> None:
    """SCHED_LOOP_RATE 50, Rover's default: ArduPilot sends no message faster than 0.8 x the
    loop, so the 50 Hz ODOMETRY each companion asks for arrives at 40 Hz, 20 and 40 ms apart.
    Every follower's companion measures that, warns once and reports it in the summary, and
    caps its commands for the 40 ms holds (``usvlink.control.sampling.StampWindow``)."""
    base = free_port_block(7)
    config = tmp_path / "realistic.toml"
    text = with_ports((ROOT / "configs" / "realistic_case2.toml").read_text(), base)
    config.write_text(text + "\n[sim.autopilot]\nparams = { SCHED_LOOP_RATE = 50 }\n")
    s = headless_fleet(config, tmp_path / "run", "--duration", "12", "--lockstep")
    for vid in ("1", "2", "3"):
        c = s["controllers"][vid]
        assert c["telemetry_rate_hz"] == pytest.approx(40.0, rel=0.01)
        assert c["telemetry_rate_warnings"] == 1
        (finding,) = c["telemetry_rate_findings"]  # 40 Hz puts no outer loop past the bound
        assert "ODOMETRY arrives at 40.0 Hz where 50 Hz was asked" in finding
        # its authority limit assumes the stream's 40 ms holds, not the 20 ms asked
        assert c["command_hold_ms"] == pytest.approx(40.0, abs=1e-6)
    assert s["controllers"]["0"]["telemetry_rate_findings"] == []  # the leader has no gains
    assert s["controllers"]["0"]["command_hold_ms"] is None
