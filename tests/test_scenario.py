"""Scenario files: the paper's cases load; every malformed file names its key and reason."""

from __future__ import annotations

import copy
import math
import subprocess
import sys
import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from usvlink.control.build import check_funnel_conditions, funnel_condition_violations
from usvlink.errors import ScenarioError
from usvlink.scenario import load_scenario, parse_scenario


@pytest.fixture(scope="module")
def case2_doc(case2_path: Path) -> dict[str, Any]:
    return tomllib.loads(case2_path.read_text())


def test_paper_case2_decodes_section_4(case2_path: Path) -> None:
    s = load_scenario(case2_path)
    assert [v.id for v in s.vessels] == [0, 1, 2, 3]
    assert [(v.id, v.follower.leader_id) for v in s.followers if v.follower] == [
        (1, 0),
        (2, 0),
        (3, 2),
    ]
    f3 = s.vessel(3).follower
    assert f3 is not None
    assert f3.min_separation_m == 3.0
    assert f3.desired_bearing_rad == pytest.approx(-math.pi / 4)
    assert f3.gains.k_distance == 5.0 and f3.gains.gamma_a == 0.01
    assert s.simulation.control_rate_hz == 200.0
    assert (s.obstacles[0].x_m, s.obstacles[0].y_m) == (15.0, 1.46)
    assert funnel_condition_violations(s) == []


def test_paper_case1_is_a_marked_violation(case1_path: Path) -> None:
    s = load_scenario(case1_path)
    assert s.allow_funnel_condition_violation
    problems = funnel_condition_violations(s)
    assert [k for k, _ in problems] == ["vessel[3].funnels.lower.initial"]
    assert all(v.follower is not None and not v.follower.avoidance for v in s.followers)


def mutate(doc: dict[str, Any], change: Callable[[dict[str, Any]], None]) -> dict[str, Any]:
    d = copy.deepcopy(doc)
    change(d)
    return d


CASES: list[tuple[str, Callable[[dict[str, Any]], None], str, str]] = [
    ("unknown key", lambda d: d["simulation"].update(speed=2), "simulation.speed", "unknown key"),
    (
        "unknown nested key",
        lambda d: d["vessel"][1]["gains"].update(k7=1.0),
        "vessel[1].gains.k7",
        "unknown key",
    ),
    (
        "wrong type",
        lambda d: d["scenario"].update(duration_s="long"),
        "scenario.duration_s",
        "expected a number",
    ),
    (
        "negative gain",
        lambda d: d["vessel"][2]["gains"].update(k_surge=-1.0),
        "vessel[2].gains.k_surge",
        "must be > 0",
    ),
    (
        "missing key",
        lambda d: d["vessel"][1].pop("comm_range_m"),
        "vessel[1].comm_range_m",
        "missing",
    ),
    (
        "funnel that widens",
        lambda d: d["vessel"][1]["funnels"]["upper"].update(final=3.0),
        "vessel[1].funnels.upper.final",
        "below initial",
    ),
    (
        "unknown hull",
        lambda d: d["vessel"][0].update(hull="titanic"),
        "vessel[0].hull",
        "cybership2_2005",
    ),
    (
        "missing leader",
        lambda d: d["vessel"][3].update(leader=9),
        "vessel[3].leader",
        "no vessel with id 9",
    ),
    (
        "physics slower than control",
        lambda d: d["simulation"].update(physics_rate_hz=300.0),
        "simulation.physics_rate_hz",
        "whole multiple",
    ),
    (
        "bearing outside assumption 4",
        lambda d: d["vessel"][1].update(desired_bearing_deg=120.0),
        "vessel[1].desired_bearing_rad",
        "Assumption 4",
    ),
    (
        "infinite value",
        lambda d: d["obstacle"][0].update(x_m=math.inf),
        "obstacle[0].x_m",
        "finite",
    ),
    (
        "duplicate id",
        lambda d: d["vessel"][2].update(id=1),
        "vessel[2].id",
        "duplicate",
    ),
]


@pytest.mark.parametrize(("label", "change", "key", "reason"), CASES, ids=[c[0] for c in CASES])
def test_malformed_scenario_names_key_and_reason(
    case2_doc: dict[str, Any],
    label: str,
    change: Callable[[dict[str, Any]], None],
    key: str,
    reason: str,
) -> None:
    with pytest.raises(ScenarioError) as err:
        parse_scenario(mutate(case2_doc, change))
    assert err.value.key == key
    assert reason in err.value.reason


def test_condition_21_refused_unless_marked(case2_doc: dict[str, Any]) -> None:
    def widen(d: dict[str, Any]) -> None:
        d["vessel"][3]["funnels"]["lower"]["initial"] = 4.4

    scenario = parse_scenario(mutate(case2_doc, widen))
    with pytest.raises(ScenarioError) as err:
        check_funnel_conditions(scenario)
    assert err.value.key == "vessel[3].funnels.lower.initial"
    assert "condition (21)" in err.value.reason

    def widen_and_mark(d: dict[str, Any]) -> None:
        widen(d)
        d["checks"] = {"allow_funnel_condition_violation": True}

    check_funnel_conditions(parse_scenario(mutate(case2_doc, widen_and_mark)))


def test_initial_error_outside_its_funnel_is_refused(case2_doc: dict[str, Any]) -> None:
    def start_far(d: dict[str, Any]) -> None:
        d["vessel"][1]["initial"]["y_m"] = -7.0  # e1(0) = 3 > rhoU(0) = 2.2

    with pytest.raises(ScenarioError) as err:
        check_funnel_conditions(parse_scenario(mutate(case2_doc, start_far)))
    assert err.value.key == "vessel[1].funnels.upper.initial"
    assert "outside its funnel" in err.value.reason


def test_cli_reports_the_key_and_exits_2(tmp_path: Path, case2_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(case2_path.read_text().replace("control_rate_hz = 200.0", "control_rate = 200"))
    proc = subprocess.run(
        [sys.executable, "-m", "sitl", "offline", str(bad), "--out", str(tmp_path / "run")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert "simulation.control_rate_hz: missing required value" in proc.stderr
    assert not (tmp_path / "run").exists()


def test_toml_syntax_error_names_the_file(tmp_path: Path) -> None:
    bad = tmp_path / "broken.toml"
    bad.write_text("[scenario\nname = 1\n")
    with pytest.raises(ScenarioError) as err:
        load_scenario(bad)
    assert err.value.key == str(bad)
    assert "not valid TOML" in err.value.reason


def test_reference_example_in_docs_parses() -> None:
    """docs/scenario.md's example is a complete, valid scenario."""
    import re

    text = (Path(__file__).parent.parent / "docs" / "scenario.md").read_text()
    match = re.search(r"```toml\n(.*?)```", text, re.S)
    assert match is not None
    scenario = parse_scenario(tomllib.loads(match.group(1)))
    assert [v.id for v in scenario.vessels] == [0, 1]
    check_funnel_conditions(scenario)
