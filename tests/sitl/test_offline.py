"""Both paper cases end to end: the offline run, its run directory and its figures."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
import pytest
from dashhelpers import unlabelled_axes

from sitl.offline import rover_channels, run_closed_loop, run_offline
from sitl.scenario import load_world
from usvlink.report.figures import FIGURE_NAMES, build_figures, write_report
from usvlink.rundir import read_timeseries, timeseries_path


@pytest.fixture(scope="module")
def case2_run(tmp_path_factory: pytest.TempPathFactory, case2_path: Path) -> tuple[Path, Any]:
    out = tmp_path_factory.mktemp("case2")
    summary = run_offline(load_world(case2_path), out)
    return out, summary


def test_case2_full_run_keeps_every_claim(case2_run: tuple[Path, Any]) -> None:
    _, s = case2_run
    assert s["duration_s"] == pytest.approx(200.0)
    assert s["constraints_held"] is True
    assert set(s["pairs"]) == {"1-0", "2-0", "3-2"}
    for key, pair in s["pairs"].items():
        assert pair["min_distance_m"] > pair["R_m"], key
        assert pair["max_distance_m"] < pair["L"], key
        assert pair["final_distance_error_m"] < 0.2, key
    assert s["pairs"]["3-2"]["min_distance_m"] > 3.0
    assert s["obstacles"]["1"]["min_distance_m"] > 1.5


def test_case2_run_directory(case2_run: tuple[Path, Any]) -> None:
    out, s = case2_run
    assert json.loads((out / "summary.json").read_text()) == s
    assert (out / "scenario.toml").read_text().startswith("# The paper's Case 2")
    resolved = json.loads((out / "scenario.json").read_text())
    assert resolved["vessel"][3]["min_separation_m"] == 3.0
    assert resolved["vessel"][3]["sim"]["hull"] == "cybership2_2005"
    assert resolved["sim"]["physics_rate_hz"] == 1000.0
    assert (out / "obstacles.csv").read_text().splitlines()[1] == "1,15,1.46,0"
    follower = read_timeseries(out / "vessel-1.csv")
    leader = read_timeseries(out / "vessel-0.csv")
    assert len(follower["t_s"]) == 40001
    assert follower["t_s"][-1] == pytest.approx(200.0)
    for column in ("x_m", "tau_u_n", "l_true_m", "e1", "rho_upper_m", "z6", "l_ob_true_m"):
        assert column in follower
    assert "e1" not in leader
    # the summary is the recorded series' extremes
    assert s["pairs"]["1-0"]["min_distance_m"] == pytest.approx(follower["l_true_m"].min(), 1e-6)
    # controller's view equals truth offline (perfect sensing)
    assert np.allclose(follower["l_m"], follower["l_true_m"], atol=1e-6)


def test_report_writes_every_figure(case2_run: tuple[Path, Any]) -> None:
    out, _ = case2_run
    written = write_report(out)
    assert {p.stem for p in written} == set(FIGURE_NAMES)
    for p in written:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert p.stat().st_size > 10_000
        assert p.with_suffix(".svg").read_text().lstrip().startswith("<?xml")


def test_every_figure_axis_names_its_quantity_and_unit(case2_run: tuple[Path, Any]) -> None:
    out, _ = case2_run
    figures = build_figures(out)
    try:
        assert {name for name, _ in figures} == set(FIGURE_NAMES)
        for name, fig in figures:
            assert not unlabelled_axes(fig), (name, unlabelled_axes(fig))
            for ax in fig.axes:  # legends sit outside the data
                legend = ax.get_legend()
                assert legend is None or legend.get_bbox_to_anchor().x0 >= ax.bbox.x1 - 1
    finally:
        for _, fig in figures:
            plt.close(fig)


def test_case1_shows_the_papers_violations(tmp_path: Path, case1_path: Path) -> None:
    """Through the real command line, as a user runs it."""
    out = tmp_path / "case1"
    proc = subprocess.run(
        [sys.executable, "-m", "sitl", "offline", str(case1_path), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["constraints_held"] is False
    assert s["obstacles"]["1"]["min_distance_m"] < 1.5 or s["pairs"]["3-2"]["min_distance_m"] < 3.0
    assert s["obstacles"]["1"]["min_distance_m"] < 1.5
    assert s["pairs"]["3-2"]["min_distance_m"] < 3.0


def test_pure_python_path_matches_the_kernel(case2_path: Path) -> None:
    """The compiled loop runs the same controller and physics code as plain Python does."""
    from sitl.dynamics.fleet import advance
    from sitl.model import build_fleet_model, initial_fleet_state
    from usvlink.control.build import follower_params
    from usvlink.control.formation import VesselPose, follower_step, initial_state
    from usvlink.numeric import clip_symmetric

    world = load_world(case2_path).variant({"scenario.duration_s": 1.0})
    record = run_closed_loop(world)

    scenario = world.fleet
    model = build_fleet_model(world)
    x = initial_fleet_state(world, model)
    followers = scenario.followers
    params = [follower_params(scenario, v.id) for v in followers]
    states = [initial_state() for _ in followers]
    obstacles = world.obstacle_table()
    dt = 1.0 / world.control_rate_hz
    substeps = round(world.sim.physics_rate_hz * dt)
    for k in range(round(scenario.duration_s / dt)):
        for f, v in enumerate(followers):
            i, j = scenario.index_of(v.id), scenario.index_of(v.leader_id)
            states[f], out = follower_step(
                params[f], states[f], VesselPose(*x[i]), VesselPose(*x[j]), obstacles, k * dt
            )
            model.commands[i] = (
                clip_symmetric(out.surge_force_n, v.max_surge_force_n),
                clip_symmetric(out.yaw_moment_nm, v.max_yaw_moment_nm),
            )
        x = advance(k * dt, x, dt / substeps, substeps, model)
    assert np.allclose(record.truth[-1], x, rtol=0, atol=1e-9)
    assert np.abs(record.truth[-1] - record.truth[0]).max() > 0.1


def _actuation(world: Any, from_s: float = 5.0) -> dict[int, tuple[float, float]]:
    """Per follower row: total variation per second of tau_u and tau_r after ``from_s``."""
    r = run_closed_loop(world)
    keep = r.t_s >= from_s
    span = r.t_s[keep][-1] - r.t_s[keep][0]
    return {
        int(i): (
            float(np.abs(np.diff(r.applied[keep, i, 0])).sum() / span),
            float(np.abs(np.diff(r.applied[keep, i, 1])).sum() / span),
        )
        for i in r.follower_rows
    }


def test_the_offline_engine_reproduces_a_networked_loops_timing(case2_path: Path) -> None:
    """[sim.offline]: a leader state one sample old, and a command applied 2 ms late."""
    base = load_world(case2_path).variant({"scenario.duration_s": 40.0})
    ideal = run_closed_loop(base)
    zero = run_closed_loop(
        base.variant({"sim.offline.leader_age_s": 0.0, "sim.offline.actuation_delay_s": 0.0})
    )
    assert np.array_equal(ideal.truth, zero.truth)  # the defaults are the paper's ideal loop
    lagged = base.variant({"sim.offline.leader_age_s": 0.005, "companion.predict_leader": False})
    lagged_run = run_closed_loop(lagged)
    assert not np.array_equal(ideal.truth, lagged_run.truth)
    predicted = run_closed_loop(base.variant({"sim.offline.leader_age_s": 0.005}))
    # brought over its age, the old leader state is nearly the ideal one (after the first
    # sample, which has no leader state yet)
    gap_lagged = np.abs(lagged_run.applied - ideal.applied)[2:].max()
    gap_predicted = np.abs(predicted.applied - ideal.applied)[2:].max()
    assert gap_predicted < 0.2 * gap_lagged


UNCAPPED = {
    f"vessel[{i}].{k}": None for i in (1, 2, 3) for k in ("surge_inertia_kg", "yaw_inertia_kgm2")
}


def test_the_sampled_data_authority_limit_ends_the_delayed_yaw_limit_cycle(
    case2_path: Path,
) -> None:
    """A command applied 2 ms after its sample: the paper's uncapped yaw-rate law of vessel 2
    limit-cycles near its eps saturation for the rest of the run; capped at m33 |e6| / T it
    stays within a few times the ideal loop's total variation (docs/controller.md)."""
    whole = load_world(case2_path)
    delayed = {"sim.offline.actuation_delay_s": 0.002}
    row2 = whole.fleet.index_of(2)
    uncapped = whole.variant(UNCAPPED)
    tv_ideal = _actuation(uncapped, 30.0)[row2][1]
    tv_uncapped_delayed = _actuation(uncapped.variant(delayed), 30.0)[row2][1]
    assert tv_uncapped_delayed > 100 * tv_ideal
    tv_capped_ideal = _actuation(whole, 30.0)[row2][1]
    tv_capped_delayed = _actuation(whole.variant(delayed), 30.0)[row2][1]
    assert tv_capped_delayed < 5 * tv_capped_ideal
    assert tv_capped_delayed < 0.001 * tv_uncapped_delayed


def test_the_own_state_brought_to_its_command_ends_the_limit_cycle_of_a_longer_delay(
    case2_path: Path,
) -> None:
    """Every command acting 8 ms (1.6 samples) after its sample: the paper's tuning at 200 Hz,
    capped, rides its yaw-rate law's eps saturation after the leader's turn begins (over the
    whole 200 s it breaks a bound: ``python bench/delay.py``); with ``[companion]
    predict_own`` (the state brought to the instant its command acts, under the commands
    acting until then) the loop is the undelayed one again, to a few millimetres
    (docs/controller.md, "Actuation delay")."""
    from sitl.summary import at_law_bound, summarise

    world = load_world(case2_path).variant({"scenario.duration_s": 60.0})
    delayed = {"sim.offline.actuation_delay_weights": [0.0] * 8 + [1.0]}
    row2 = world.fleet.index_of(2)

    def run(w: Any) -> tuple[bool, float, float]:
        r = run_closed_loop(w)
        late = r.t_s >= 30.0
        s = summarise(w, "offline", r.t_s, r.truth, None)
        bound = float(at_law_bound(w, 2, r.applied[:, row2, :])[late].mean())
        return bool(s["constraints_held"]), bound, float(s["pairs"]["2-0"]["min_distance_m"])

    held_ideal, bound_ideal, closest_ideal = run(world)
    _, bound_plain, _ = run(world.variant(delayed))
    held_ahead, bound_ahead, closest_ahead = run(
        world.variant({**delayed, "companion.predict_own": True})
    )
    assert held_ideal and bound_ideal < 0.01
    assert bound_plain > 0.9
    assert held_ahead and bound_ahead < 0.01
    assert closest_ahead == pytest.approx(closest_ideal, abs=0.005)
    # without a delay there is nothing to bring ahead: the same run, bit for bit
    same = run_closed_loop(world.variant({"companion.predict_own": True}))
    assert np.array_equal(same.truth, run_closed_loop(world).truth)


def test_offline_commands_as_rover_reads_them(case2_path: Path) -> None:
    """``quantise_commands``: every applied command is what the networked autopilot applies to
    the companion's setpoint (``sitl.autopilot.channels``): throttle in whole percent of its
    limit, steering in 1/4500; without it the commands are not in steps."""
    from sitl.autopilot.channels import rover_applied
    from sitl.autopilot.vehicle import Autopilot, AutopilotConfig
    from usvlink.mavlink.codec import ManualControl, RoverMode, axis_from_unit

    world = load_world(case2_path).variant({"scenario.duration_s": 5.0})
    rows = world.fleet.followers
    limits = np.array([(v.max_surge_force_n, v.max_yaw_moment_nm) for v in rows])

    def steps(w: Any) -> Any:
        r = run_closed_loop(w)
        return r.applied[:, r.follower_rows] / (limits / np.array([100.0, 4500.0]))

    q = steps(world.variant({"sim.offline.quantise_commands": True}))
    assert np.abs(q - np.round(q)).max() < 1e-6
    assert np.abs(q).max() > 10  # not all zero
    raw = steps(world)
    assert np.abs(raw - np.round(raw)).max() > 0.1
    # the offline reading and mixing are the simulated autopilot's, bit for bit, over both
    # channels together, for both frames and the steer types that reverse or keep the steering
    frames = {"servo": (26, 70), "skid": (73, 74)}
    for frame, steer_type in (("servo", 0), ("servo", 3), ("skid", 0), ("skid", 3)):
        servo1, servo3 = frames[frame]
        w = world.variant(
            {
                "sim.autopilot.params.SERVO1_FUNCTION": servo1,
                "sim.autopilot.params.SERVO3_FUNCTION": servo3,
                "sim.autopilot.params.PILOT_STEER_TYPE": steer_type,
            }
        )
        params = tuple(w.autopilot.params.items())
        ap = Autopilot(AutopilotConfig(2, 500.0, 500.0, False, params, rc_input="on_arrival"))
        ap.handle_manual_control(ManualControl(255, 191, 2, 0, 0, 0, 0), 0.0)  # a GCS seen
        ap.armed, ap.mode = True, RoverMode.MANUAL
        ch = rover_channels(w)
        assert bool(ch[2, 1]) == (frame == "skid")
        scaled = reversed_ = 0
        for surge in np.linspace(-520.0, 520.0, 261):
            for yaw in (-510.0, -260.0, -3.0, 0.0, 41.0, 499.0):
                x = axis_from_unit(max(-1.0, min(1.0, surge / 500.0)))
                y = axis_from_unit(max(-1.0, min(1.0, yaw / 500.0)))
                ap.handle_manual_control(ManualControl(255, 191, 2, 0, y, x, 0), 0.0)
                u, r = max(-500.0, min(500.0, surge)), max(-500.0, min(500.0, yaw))
                expected = rover_applied(
                    u, r, 500.0, 500.0, tuple(ch[0]), tuple(ch[1]), int(ch[2, 0]), bool(ch[2, 1])
                )
                assert ap.actuator_commands() == expected
                scaled += abs(expected[0]) + abs(expected[1]) < abs(u) + abs(r) - 10.0
                reversed_ += expected[1] * r < -1.0
        assert (scaled > 100) == (frame == "skid")  # only a skid-steering boat scales back
        # the steering as sent: a servo boat with type 0, a skid-steering one with 3
        assert (reversed_ > 100) == ((frame, steer_type) in (("servo", 3), ("skid", 0)))


def test_offline_rover_path_refuses_a_throttle_slew(case2_path: Path) -> None:
    """The offline loop has no main loop to slew the throttle on: with Rover's setpoint path
    and ``MOT_SLEWRATE`` on, it names the key instead of running another loop."""
    from usvlink.errors import ScenarioError

    world = load_world(case2_path).variant(
        {
            "scenario.duration_s": 1.0,
            "sim.offline.quantise_commands": True,
            "sim.autopilot.params.MOT_SLEWRATE": 100,
        }
    )
    with pytest.raises(ScenarioError, match="MOT_SLEWRATE") as refused:
        run_closed_loop(world)
    assert refused.value.key == "sim.autopilot.params.MOT_SLEWRATE"
    run_closed_loop(world.variant({"sim.offline.quantise_commands": False}))  # the ideal loop


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("MOT_REV_DELAY", 0.3),
        ("MOT_THR_MAX", 80),
        ("MOT_THR_MIN", 5),
        ("MOT_THST_EXPO", 0.4),
        ("MOT_THST_ASYM", 1.5),
        ("MOT_STR_THR_MIX", 0.8),
        ("MANUAL_STR_EXPO", 0.35),
    ],
)
def test_offline_rover_path_refuses_motor_parameters_it_does_not_apply(
    case2_path: Path, name: str, value: float
) -> None:
    """The offline loop applies the motors' output stage at the firmware's defaults only
    (``sitl.offline.OFFLINE_MOTOR_DEFAULTS``). The skid-steering mixer's two are refused on a
    skid-steering boat, and taken on one with a steering servo, which does not use them."""
    from sitl.offline import SKID_ONLY, rover_channels
    from usvlink.errors import ScenarioError

    key = f"sim.autopilot.params.{name}"
    skid = {"sim.autopilot.params.SERVO1_FUNCTION": 73, "sim.autopilot.params.SERVO3_FUNCTION": 74}
    world = load_world(case2_path).variant({key: value})
    with pytest.raises(ScenarioError, match=name) as refused:
        rover_channels(world.variant(skid))
    assert refused.value.key == key
    if name in SKID_ONLY:
        assert rover_channels(world)[2][1] == 0  # a servo boat: taken
    else:
        with pytest.raises(ScenarioError, match=name):
            rover_channels(world)


def test_offline_timing_must_fit_the_samples(case2_doc: dict[str, Any]) -> None:
    from scenario_helpers import assert_refused

    from sitl.scenario import parse_world

    assert_refused(
        parse_world,
        case2_doc,
        lambda d: d["sim"].update(offline={"leader_age_s": 0.0072}),
        "sim.offline.leader_age_s",
        "whole number of offline samples",
    )
    assert_refused(
        parse_world,
        case2_doc,
        lambda d: d["sim"].update(offline={"actuation_delay_s": 0.005}),
        "sim.offline.actuation_delay_s",
        "below one control sample",
    )


def test_offline_followers_without_a_young_enough_leader_state_hold_then_stop(
    case2_path: Path,
) -> None:
    world = load_world(case2_path).variant(
        {"scenario.duration_s": 3.0, "sim.radio.loss_probability": 1.0}
    )
    r = run_closed_loop(world)
    cc = world.fleet.companion
    after = r.t_s > cc.leader_max_age_s + cc.hold_last_s + 0.01
    followers = r.follower_rows
    assert np.abs(r.applied[:, followers][after]).max() == 0.0
    assert np.abs(r.applied[:, followers][~after]).max() > 0.0  # held until then


def test_realistic_case2_holds_offline_for_twenty_seeds_in_a_row() -> None:
    """50 Hz telemetry, a 10 Hz radio with 100 ms +- 30 ms and 20 % bursty loss: our tuning
    (docs/controller.md) keeps every claim, every seed."""
    from sitl.summary import at_law_bound, summarise

    world = load_world(Path(__file__).resolve().parents[2] / "configs" / "realistic_case2.toml")
    for seed in range(1, 21):
        w = world.variant({"sim.radio.seed": seed})
        r = run_closed_loop(w)
        s = summarise(w, "offline", r.t_s, r.truth, None)
        assert s["constraints_held"], (seed, s["violations"])
        assert max(p["final_distance_error_m"] for p in s["pairs"].values()) < 0.2, seed
        late = r.t_s >= 30.0
        assert max(float(r.saturated[late, i].mean()) for i in r.follower_rows) <= 0.05, seed
        # nor at the law's own bound, below the actuator limit (before the pair 1-0 bearing
        # funnel was slowed, seeds 5, 8 and 12 rode it for 5.5-19 % of the samples)
        for f, i in zip(w.fleet.followers, r.follower_rows, strict=True):
            assert float(at_law_bound(w, f.id, r.applied[:, i, :])[late].mean()) <= 0.05, seed


def test_realistic_case2_at_20_hz_holds_with_our_outer_gains_and_breaks_with_the_papers() -> None:
    """ODOMETRY at 20 Hz over the realistic radio: with the outer gains k1-k3 halved (ours) the
    distance loop removes 1.25 of its error per sample and the claims hold; at the paper's
    gains it would remove 2.5, past the forward-Euler bound of 2, and they break. With the
    scenario's cap (``outer_gain_per_sample_max = 1.25``) the paper's gains are scaled back
    below the bound where they pass it, and the claims hold again. The commands act as they
    arrive: Rover's 50 Hz read of its RC input adds 10-20 ms to each 50 ms sample, and with it
    2 of 40 seeds break vessel 1's obstacle clearance (docs/controller.md, "Rover reads its
    setpoints at 50 Hz"); this is the outer loops' bound alone."""
    from sitl.summary import summarise

    world = load_world(Path(__file__).resolve().parents[2] / "configs" / "realistic_case2.toml")
    assert world.fleet.controller.outer_gain_per_sample_max == 1.25
    at_20_hz = {
        "controller.control_rate_hz": 20.0,
        "sim.log_rate_hz": 20.0,
        "sim.offline.leader_age_s": 0.05,
        "sim.offline.engage_s": 0.05,
        "sim.autopilot.rc_input": "on_arrival",
    }
    uncapped: dict[str, Any] = {"controller.outer_gain_per_sample_max": None}
    papers = {
        f"vessel[{k}].gains.{name}": 2.0 * getattr(world.fleet.vessels[k].follower.gains, name)
        for k in (1, 2, 3)
        for name in ("k_distance", "k_bearing", "k_heading")
    }
    assert papers["vessel[1].gains.k_distance"] == 10.0  # the paper's k_1,1

    def held(changes: dict[str, Any], seed: int) -> dict[str, Any]:
        w = world.variant({**at_20_hz, **changes, "sim.radio.seed": seed})
        r = run_closed_loop(w)
        return summarise(w, "offline", r.t_s, r.truth, None)

    for seed in (1, 2):
        s = held(uncapped, seed)
        assert s["constraints_held"], (seed, s["violations"])
        assert max(p["final_distance_error_m"] for p in s["pairs"].values()) < 0.2, seed
        assert not held({**uncapped, **papers}, seed)["constraints_held"], seed
    s = held(papers, 1)
    assert s["constraints_held"], s["violations"]


def test_drawn_actuation_delays_follow_their_weights(case2_path: Path) -> None:
    """``actuation_delay_weights``: per follower and sample, the share of each delay matches its
    weight within sampling error, the draw is the same for the same seed and another for
    another, and a delay reaching past the next sample is kept."""
    from sitl.offline import actuation_delays

    world = load_world(case2_path)
    assert actuation_delays(world, 100).shape == (3, 0)  # the ideal loop: no delays at all
    weighted = world.variant({"sim.offline.actuation_delay_weights": [1.0, 2.0, 1.0]})
    k_last = 20_000
    d = actuation_delays(weighted, k_last)
    assert d.shape == (3, k_last + 1)
    n = d.size
    for steps, p in ((0, 0.25), (1, 0.5), (2, 0.25)):
        share = float((d == steps).mean())
        assert abs(share - p) < 4 * math.sqrt(p * (1 - p) / n), (steps, share)
    assert np.array_equal(d, actuation_delays(weighted, k_last))
    other = weighted.variant({"sim.radio.seed": 7})
    assert not np.array_equal(d, actuation_delays(other, k_last))
    late = world.variant(
        {"sim.offline.actuation_delay_s": 0.003, "sim.offline.actuation_delay_weights": [0, 0, 1]}
    )
    assert (actuation_delays(late, 10) == 5).all()  # 3 + 2 steps: the next sample's first


def test_a_delay_past_the_next_sample_acts_in_order(case2_path: Path) -> None:
    """Commands drawn to act 0 or 7 physics steps (1.4 samples at 200 Hz) after their sample
    act in their samples' order: one drawn to act before its predecessor waits for it. So the
    force applied at each log row (taken before that sample's steps) is the one computed at
    the newest sample whose command and all before it have reached their step."""
    from sitl.offline import acted_delays
    from usvlink.control.formation import DIAGNOSTIC_COLUMNS

    world = load_world(case2_path).variant(
        {"scenario.duration_s": 5.0, "sim.offline.actuation_delay_weights": [1] + [0] * 6 + [1]}
    )
    rec = run_closed_loop(world)
    substeps = round(world.sim.physics_rate_hz / world.offline_grid_hz)
    col = DIAGNOSTIC_COLUMNS.index("tau_u_cmd_n")
    assert rec.actuation_delays.max() == 7
    k = np.arange(rec.actuation_delays.shape[1])
    for f, row in enumerate(rec.follower_rows):
        due = k * substeps + rec.actuation_delays[f]
        due[0] = 0  # the first sample's command acts at once
        acted = np.maximum.accumulate(due)  # behind every earlier one
        newest = np.searchsorted(acted, k[1:] * substeps - 1, side="right") - 1
        applied = rec.applied[1:, row, 0]
        computed = rec.diagnostics[newest, f, col]
        unsaturated = np.abs(computed) < world.fleet.vessels[row].max_surge_force_n
        assert unsaturated.sum() > 100
        assert np.array_equal(applied[unsaturated], computed[unsaturated])
        overtaken = (due[1:] < acted[:-1]).sum()  # samples whose command waited
        assert overtaken > 100
        # what the run directory's actuation_delay_s says: the delay the command acted after
        assert np.array_equal(acted_delays(rec)[f, 1:], acted[1:] - k[1:] * substeps)


def test_one_drawn_step_is_the_fixed_delay_of_one_step(case2_path: Path) -> None:
    """Each follower switching at its own physics step (the drawn path) and all of them after a
    fixed delay (the fixed path) give the same run when every draw is one step."""
    world = load_world(case2_path).variant({"scenario.duration_s": 10.0})
    fixed = run_closed_loop(world.variant({"sim.offline.actuation_delay_s": 0.001}))
    drawn = run_closed_loop(world.variant({"sim.offline.actuation_delay_weights": [0, 1]}))
    assert np.array_equal(fixed.truth, drawn.truth)
    ideal = run_closed_loop(world)
    assert not np.array_equal(ideal.truth, drawn.truth)


def test_float32_telemetry_rounds_what_the_controllers_see(case2_path: Path) -> None:
    """The controllers see the states as ODOMETRY's float32 carries them: their distance to the
    leader differs from the truth by float32 rounding, never more, and not at all without it."""
    from usvlink.control.formation import DIAGNOSTIC_COLUMNS

    world = load_world(case2_path).variant({"scenario.duration_s": 5.0})
    col = DIAGNOSTIC_COLUMNS.index("l_m")

    def seen_minus_true(w: Any) -> Any:
        from sitl.summary import control_points

        r = run_closed_loop(w)
        xb, yb = control_points(w, r.truth)
        i, j = r.follower_rows[0], r.leader_rows[0]
        true = np.hypot(xb[:, i] - xb[:, j], yb[:, i] - yb[:, j])
        return r.diagnostics[1:, 0, col] - true[1:]

    assert np.abs(seen_minus_true(world)).max() < 1e-9
    rounded = np.abs(seen_minus_true(world.variant({"sim.offline.float32_telemetry": True})))
    assert 1e-8 < rounded.max() < 1e-5


def test_offline_time_series_carry_the_link_ages_the_summary_reports(tmp_path: Path) -> None:
    """An offline run over the realistic radio writes each follower's leader state age and
    actuation delay per sample, so its report draws the link figure a networked run has: the
    ages are whole control samples, at least the pipeline's, their spread the comms model's."""
    world = load_world(Path(__file__).resolve().parents[2] / "configs" / "realistic_case2.toml")
    world = world.variant({"scenario.duration_s": 40.0})
    assert world.log_rate_hz == world.control_rate_hz
    s = run_offline(world, tmp_path)
    rate = world.control_rate_hz
    for v in world.fleet.followers:
        d = read_timeseries(timeseries_path(tmp_path, v.id))
        age = d["leader_age_s"]
        # the initial state at the first sample, none until the first broadcast lands, then
        # always one
        heard = np.flatnonzero(np.isfinite(age[1:]))[0] + 1
        assert age[0] == 0.0 and np.isfinite(age[heard:]).all()
        assert d["t_s"][heard] <= 0.5
        age = age[heard:]
        assert np.allclose(age * rate, np.round(age * rate), atol=1e-6)
        assert age.min() >= world.sim.offline.leader_age_s - 1e-9
        used = age[age <= world.fleet.companion.leader_max_age_s + 1e-9] * 1e3
        reported = s["leader_age_used_ms"][str(v.id)]
        # logged at every sample here (50 Hz), so the same ages as the summary's
        assert np.percentile(used, 50) == pytest.approx(reported["p50"])
        assert used.max() == pytest.approx(reported["max"])
        assert (d["actuation_delay_s"] >= 0).all()
    names = {name for name, fig in build_figures(tmp_path) if plt.close(fig) is None}
    assert names == set(FIGURE_NAMES)


def test_the_offline_engine_samples_on_the_autopilots_loop_ticks() -> None:
    """SCHED_LOOP_RATE 50 and ODOMETRY asked for at 50 Hz: the networked autopilot sends every
    25 ms on 20 ms ticks (tests/sitl/test_streams.py), and ``sitl offline`` samples the same
    ticks: 40, 60, 80, 100, 140 ms, ... Its followers' commands change at those ticks only, and
    they count 40 samples a second. At the fleet's 400 Hz loop every control sample is taken.
    At 63 Hz the ticks (15.873 ms) fall between control samples: the offline grid is then the
    physics step, and the samples are the steps at or after the ticks, as the simulator takes
    them (tests/sitl/test_lockstep.py compares the two at 300 Hz)."""
    from sitl.offline import leader_ages_used_ms, telemetry_samples
    from usvlink.control.formation import DIAGNOSTIC_COLUMNS

    world = load_world(Path(__file__).resolve().parents[2] / "configs" / "realistic_case2.toml")
    assert telemetry_samples(world, 500).all()
    loop50 = world.variant(
        {"sim.autopilot.params.SCHED_LOOP_RATE": 50, "scenario.duration_s": 10.0}
    )
    mask = telemetry_samples(loop50, 500)
    assert list(np.flatnonzero(mask[:16])) == [0, 2, 3, 4, 5, 7, 8, 9, 10, 12, 13, 14, 15]
    assert mask[1:501].sum() == 400  # 40 Hz over 10 s
    loop63 = world.variant({"sim.autopilot.params.SCHED_LOOP_RATE": 63})
    assert loop63.offline_grid_hz == 1000.0 and loop50.offline_grid_hz == 50.0
    # due every 20 ms from boot (1 s before the start), sent at the next 15.873 ms tick
    # (1015.872, 1031.745, 1047.618, 1063.491, 1095.237 ms, ...), taken at the next 1 ms step
    first = np.flatnonzero(telemetry_samples(loop63, 130))
    assert list(first) == [0, 16, 32, 48, 64, 96, 112, 127]

    r = run_closed_loop(loop50)
    col = DIAGNOSTIC_COLUMNS.index("tau_u_cmd_n")
    for f in range(len(r.follower_rows)):
        # the controllers' own commands (their actions come up to one tick later, delayed)
        changed = np.flatnonzero(np.diff(r.diagnostics[:, f, col]) != 0) + 1
        assert len(changed) > 300 and mask[changed].all()

    ages = leader_ages_used_ms(loop50, r)
    assert all(a is not None and a["samples"] <= 401 for a in ages.values())


def test_the_authority_limit_assumes_the_streams_longest_hold(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """At SCHED_LOOP_RATE 50 a follower's commands are held 20 or 40 ms. Capped at the dead-beat
    command for 20 ms, a command held 40 ms removes twice its error, the edge of stability:
    with the paper's yaw-rate funnel (final width 0.1 rad/s), where the cap binds, the yaw
    moment then varies twice as much. Judged from the stream before the start, the cap
    assumes 40 ms; at the fleet's 400 Hz loop nothing changes."""
    import sitl.offline as offline
    from usvlink.control.build import follower_params

    world = load_world(Path(__file__).resolve().parents[2] / "configs" / "realistic_case2.toml")
    params = tuple(follower_params(world.fleet, v.id) for v in world.fleet.followers)
    k_last = round(40.0 * world.control_rate_hz)
    assert offline.held_params(world, params, k_last) == [(0, params)]
    tight = world.variant(
        {
            "sim.autopilot.params.SCHED_LOOP_RATE": 50,
            "scenario.duration_s": 40.0,
            "vessel[1].funnels.yaw_rate.final": 0.1,
            "vessel[2].funnels.yaw_rate.final": 0.1,
        }
    )
    ((k_held, held),) = offline.held_params(tight, params, k_last)
    # judged from the stream before the start (asked for at boot, a second before)
    assert k_held == 0 and all(p.sample_period_s == 0.04 for p in held)

    def yaw_variation(record: Any) -> list[float]:
        late = record.t_s >= 20.0
        return [
            float(np.abs(np.diff(record.applied[late, i, 1])).sum() / 20.0)
            for i in record.follower_rows[:2]
        ]

    assumed_long = yaw_variation(run_closed_loop(tight))
    monkeypatch.setattr(offline, "held_params", lambda w, p, k: [(0, p)])
    assumed_asked = yaw_variation(run_closed_loop(tight))
    for long, asked in zip(assumed_long, assumed_asked, strict=True):
        assert long < 0.7 * asked, (assumed_long, assumed_asked)
