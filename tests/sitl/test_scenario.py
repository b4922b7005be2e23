"""The simulator's side of a scenario file: its tables validated with the same precision, the
two sides checked against each other, and the paper's start conditions as an explicit check."""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from scenario_helpers import assert_refused, mutate

from sitl.scenario import load_world, parse_world, set_key
from usvlink.control.conditions import check_funnel_conditions, funnel_condition_violations
from usvlink.errors import ScenarioError

ROOT = Path(__file__).resolve().parents[2]


def test_paper_case2_world(case2_path: Path) -> None:
    w = load_world(case2_path)
    assert w.sim.physics_rate_hz == 1000.0 and w.log_rate_hz == 200.0
    assert [s.hull for s in w.vessels] == ["cybership2_2005"] * 4
    assert w.initial_poses()[3].north_m == -5.0
    assert (w.obstacles[0].north_m, w.obstacles[0].east_m) == (15.0, 1.46)
    assert [seg.t_start_s for seg in w.sim.leader_path] == [0.0, 20.0, 60.0]
    assert w.sim.leader_path[1].yaw_rate_omega_radps == pytest.approx(math.pi / 20)
    assert w.radio_range_m() == 10.0
    assert w.autopilot.rates_hz["HEARTBEAT"] == 1.0
    assert funnel_condition_violations(w.fleet, w.initial_poses(), w.obstacle_table()) == []


def test_paper_case1_is_a_marked_violation(case1_path: Path) -> None:
    w = load_world(case1_path)
    assert w.fleet.checks.allow_funnel_condition_violation
    problems = funnel_condition_violations(w.fleet, w.initial_poses(), w.obstacle_table())
    assert [k for k, _ in problems] == ["vessel[3].funnels.lower.initial"]
    assert all(not f.avoidance for f in w.fleet.followers)


CASES: list[tuple[str, Callable[[dict[str, Any]], None], str, str]] = [
    ("no sim table", lambda d: d.pop("sim"), "sim", "missing required table"),
    ("unknown sim key", lambda d: d["sim"].update(speed=2), "sim.speed", "unknown key"),
    (
        "unknown hull",
        lambda d: d["vessel"][0]["sim"].update(hull="titanic"),
        "vessel[0].sim.hull",
        "cybership2_2005",
    ),
    (
        "missing initial state",
        lambda d: d["vessel"][2]["sim"].pop("initial"),
        "vessel[2].sim.initial",
        "missing required value",
    ),
    (
        "physics slower than control",
        lambda d: d["sim"].update(physics_rate_hz=300.0),
        "sim.physics_rate_hz",
        "whole multiple",
    ),
    (
        "infinite obstacle",
        lambda d: d["sim"]["obstacle"][0].update(x_m=math.inf),
        "sim.obstacle[0].x_m",
        "must be finite",
    ),
    (
        "loss beyond 1",
        lambda d: d["sim"].update(radio={"loss_probability": 1.5}),
        "sim.radio.loss_probability",
        "must be <= 1",
    ),
    (
        "unknown telemetry message",
        lambda d: d["sim"].update(autopilot={"rates_hz": {"ODOMETER": 5.0}}),
        "sim.autopilot.rates_hz",
        "unknown telemetry message 'ODOMETER'",
    ),
    (
        "path out of order",
        lambda d: d["sim"]["leader_path"][2].update(t_start_s=10.0),
        "sim.leader_path",
        "in order of t_start_s",
    ),
    (
        "zeta that does not match the hull",
        lambda d: d["vessel"][1].update(control_point_offset_m=0.5),
        "vessel[1].control_point_offset_m",
        "m23/m22 is 0.0323905325443787",
    ),
    (
        "unknown security level",
        lambda d: d["sim"].update(security="signed-ish"),
        "sim.security",
        "'open', 'signed' or 'secure'",
    ),
    (
        "disturbance without a period",
        lambda d: d["vessel"][1]["sim"].update(disturbance={"amplitude": [0.1, 0.0, 0.0]}),
        "vessel[1].sim.disturbance.period_s",
        "must be > 0 where amplitude is non-zero",
    ),
    (
        "a boot time between milliseconds",
        lambda d: d["vessel"][2]["sim"].update(booted_before_s=12.0005),
        "vessel[2].sim.booted_before_s",
        "whole number of milliseconds",
    ),
]


def test_autopilots_that_booted_apart_are_refused_in_lockstep_and_in_a_replay(
    case2_doc: dict[str, Any], tmp_path: Path
) -> None:
    """Lockstep and the replay take each companion's telemetry clock for the simulator's:
    a vessel whose autopilot booted before the run is refused by its key, before any socket
    or run directory is opened."""
    from sitl.replay import replay_world
    from sitl.run import FleetSim
    from usvlink.errors import RunDirectoryError

    world = parse_world(case2_doc).variant({"vessel[2].sim.booted_before_s": 600.0})
    assert world.vessels[2].booted_us == 600_000_000
    with pytest.raises(ScenarioError, match=re.escape("vessel[2].sim.booted_before_s")):
        FleetSim(world, tmp_path / "run", lockstep=True)
    (tmp_path / "net").mkdir()
    (tmp_path / "net" / "summary.json").write_text(json.dumps({"mode": "sitl", "duration_s": 1}))
    with pytest.raises(RunDirectoryError, match=re.escape("vessel[2].sim.booted_before_s")):
        replay_world(world, tmp_path / "net")


@pytest.mark.parametrize(("label", "change", "key", "reason"), CASES, ids=[c[0] for c in CASES])
def test_malformed_sim_tables_name_key_and_reason(
    case2_doc: dict[str, Any],
    label: str,
    change: Callable[[dict[str, Any]], None],
    key: str,
    reason: str,
) -> None:
    assert_refused(parse_world, case2_doc, change, key, reason)


def test_condition_21_refused_unless_marked(case2_doc: dict[str, Any]) -> None:
    def widen(d: dict[str, Any]) -> None:
        d["vessel"][3]["funnels"]["lower"]["initial"] = 4.4

    w = parse_world(mutate(case2_doc, widen))
    with pytest.raises(ScenarioError) as err:
        check_funnel_conditions(w.fleet, w.initial_poses(), w.obstacle_table())
    assert err.value.key == "vessel[3].funnels.lower.initial"
    assert "condition (21)" in err.value.reason

    def widen_and_mark(d: dict[str, Any]) -> None:
        widen(d)
        d["checks"] = {"allow_funnel_condition_violation": True}

    w = parse_world(mutate(case2_doc, widen_and_mark))
    check_funnel_conditions(w.fleet, w.initial_poses(), w.obstacle_table())


def test_initial_error_outside_its_funnel_is_refused(case2_doc: dict[str, Any]) -> None:
    def start_far(d: dict[str, Any]) -> None:
        d["vessel"][1]["sim"]["initial"]["y_m"] = -7.0  # e1(0) = 3 > rhoU(0) = 2.2

    w = parse_world(mutate(case2_doc, start_far))
    with pytest.raises(ScenarioError) as err:
        check_funnel_conditions(w.fleet, w.initial_poses(), w.obstacle_table())
    assert err.value.key == "vessel[1].funnels.upper.initial"
    assert "outside its funnel" in err.value.reason


def sitl_offline(*args: str) -> subprocess.CompletedProcess[str]:
    """``sitl offline ARGS`` in a subprocess, its output captured."""
    return subprocess.run(
        [sys.executable, "-m", "sitl", "offline", *args],
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_cli_reports_the_key_and_exits_2(tmp_path: Path, case2_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(case2_path.read_text().replace("physics_rate_hz = 1000.0", "physics_hz = 1"))
    proc = sitl_offline(str(bad), "--out", str(tmp_path / "run"))
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == ["sitl: error: sim.physics_hz: unknown key"]
    assert not (tmp_path / "run").exists()


def test_cli_set_changes_a_key_and_names_a_wrong_one(tmp_path: Path, case2_path: Path) -> None:
    """``sitl offline --set KEY=VALUE``: the key is changed for the run (its resolved scenario
    says so) and a key the scenario does not have is refused by name before anything runs."""
    out = tmp_path / "run"
    sets = ["--set", "scenario.duration_s=1", "--set", "sim.offline.quantise_commands=true"]
    proc = sitl_offline(str(case2_path), "-q", "--out", str(out), *sets)
    assert proc.returncode == 0, proc.stderr
    resolved = json.loads((out / "scenario.json").read_text())
    assert resolved["scenario"]["duration_s"] == 1.0
    assert resolved["sim"]["offline"]["quantise_commands"] is True
    bad = tmp_path / "bad"
    proc = sitl_offline(str(case2_path), "-q", "--out", str(bad), "--set", "sim.offline.quantize=1")
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == ["sitl: error: sim.offline.quantize: unknown key"]
    assert not bad.exists()


def test_variant_changes_dotted_keys_and_validates_again(case2_path: Path) -> None:
    w = load_world(case2_path)
    v = w.variant({"controller.control_rate_hz": 1000.0, "vessel[*].sim.hull": "cybership2_2004"})
    assert v.control_rate_hz == 1000.0 and w.control_rate_hz == 200.0
    assert {s.hull for s in v.vessels} == {"cybership2_2004"}
    with pytest.raises(ScenarioError, match=r"sim\.physics_rate_hz"):
        w.variant({"controller.control_rate_hz": 300.0})  # 1 kHz physics is no multiple of it


def test_set_key_creates_tables() -> None:
    doc: dict[str, Any] = {"vessel": [{}, {}]}
    set_key(doc, "sim.radio.latency_s", 0.1)
    set_key(doc, "vessel[1].sim.hull", "x")
    assert doc == {"vessel": [{}, {"sim": {"hull": "x"}}], "sim": {"radio": {"latency_s": 0.1}}}


def test_reference_example_in_docs_parses() -> None:
    """docs/scenario.md's example is a complete, valid scenario that meets (21)-(22)."""
    text = (ROOT / "docs" / "scenario.md").read_text()
    match = re.search(r"```toml\n(.*?)```", text, re.S)
    assert match is not None
    w = parse_world(tomllib.loads(match.group(1)))
    assert [v.id for v in w.fleet.vessels] == [0, 1]
    check_funnel_conditions(w.fleet, w.initial_poses(), w.obstacle_table())


def test_sitl_fleet_without_a_scenario_finds_the_papers_from_any_directory(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from sitl.cli import build_parser

    monkeypatch.chdir(tmp_path)  # not the repository
    config = Path(build_parser().parse_args(["fleet"]).config)
    assert config.is_absolute() and config.name == "paper_case2.toml"
    assert load_world(config).name == "paper_case2"
