"""The autopilot's parameter table and parameter files: names, types, ranges, MAVProxy's
``.parm`` format, and what a scenario or ``--params`` may set."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from sitl.autopilot.params import (
    ROVER_PARAMETERS,
    SPECS,
    ParameterTable,
    check_assignments,
    format_parm,
    load_parm,
    parse_parm,
)
from sitl.scenario import FLEET_PARAMETERS, load_world
from usvlink.errors import ScenarioError

ROOT = Path(__file__).resolve().parents[2]


def test_defaults_lie_inside_their_own_ranges() -> None:
    for spec in ROVER_PARAMETERS:
        assert spec.low <= spec.default <= spec.high, spec.name
        assert not spec.integer or spec.default == int(spec.default), spec.name
    assert len(SPECS) == len(ROVER_PARAMETERS)  # names unique


def test_the_shipped_rover_file_is_the_fleets_file_but_for_the_gcs_range() -> None:
    """configs/rover-boat.parm (docs/real-rover.md) and the simulated fleet agree, apart from
    the ids MAVSDK needs in simulation."""
    shipped = load_parm(ROOT / "configs" / "rover-boat.parm")
    fleet = {**FLEET_PARAMETERS}
    assert fleet.pop("MAV_GCS_SYSID") == 245 and fleet.pop("MAV_GCS_SYSID_HI") == 255
    assert (shipped.pop("MAV_GCS_SYSID"), shipped.pop("MAV_GCS_SYSID_HI")) == (255, 0)
    for name in ("WP_SPEED", "WP_RADIUS", "ATC_STR_RAT_MAX"):
        del fleet[name]  # the simulated leader's navigation, at the paper's scale
    for name, value in fleet.items():
        assert shipped[name] == value, name


def test_a_set_is_checked_and_rounded_for_integers() -> None:
    table = ParameterTable({"SYSID_THISMAV": 3}, {})
    assert table["SYSID_THISMAV"] == 3
    assert table.set("FS_ACTION", 5.0) is None and table["FS_ACTION"] == 5
    assert table.set("FS_ACTION", 2.5) == "not an integer"
    assert table.set("FS_GCS_TIMEOUT", 1.0) == "outside [2, 120]"
    assert table.set("FS_TIMEOUT", float("nan")) == "not a finite number"
    assert table.set("SYSID_THISMAV", 4.0) == "read-only" and table["SYSID_THISMAV"] == 3
    assert table.set("NO_SUCH", 1.0) == "unknown parameter"


def test_parm_files_round_trip_and_name_the_bad_line(tmp_path: Path) -> None:
    items = ParameterTable({}, {"FS_TIMEOUT": 2.5}).items()
    assert parse_parm(format_parm(items)) == dict(items)
    assert parse_parm("# comment\nFS_TIMEOUT,2\n\nRC3_DZ 0 # trailing\n") == {
        "FS_TIMEOUT": 2.0,
        "RC3_DZ": 0.0,
    }
    with pytest.raises(ScenarioError, match=r"x\.parm:2"):
        parse_parm("FS_TIMEOUT 2\nFS_ACTION\n", "x.parm")
    bad = tmp_path / "bad.parm"
    bad.write_text("FS_TIMEOUT 0.2\n")
    with pytest.raises(ScenarioError, match=r"bad.parm: FS_TIMEOUT: outside \[1, 100\]"):
        load_parm(bad)
    with pytest.raises(ScenarioError, match="FRAME_CLASS: read-only"):
        check_assignments({"FRAME_CLASS": 2})


def test_a_scenario_names_the_parameter_it_cannot_set(tmp_path: Path) -> None:
    text = (ROOT / "configs" / "paper_case2.toml").read_text()
    path = tmp_path / "case2.toml"
    path.write_text(text + "\n[sim.autopilot.params]\nFS_GCS_TIMEOUT = 4\n")
    assert load_world(path).autopilot.params["FS_GCS_TIMEOUT"] == 4  # over the fleet's file
    assert load_world(path).autopilot.params["RC3_DZ"] == 0  # the fleet's file kept
    path.write_text(text + "\n[sim.autopilot.params]\nFS_TIMOUT = 4\n")
    unknown = r"sim\.autopilot\.params: FS_TIMOUT: unknown parameter"
    with pytest.raises(ScenarioError, match=unknown):
        load_world(path)


def test_sitl_refuses_a_bad_params_file_naming_it(tmp_path: Path) -> None:
    bad = tmp_path / "bad.parm"
    bad.write_text("FS_GCS_TIMEOUT 1\n")
    done = subprocess.run(
        [sys.executable, "-m", "sitl", "run", str(ROOT / "configs" / "paper_case2.toml"),
         "--params", str(bad), "--out", str(tmp_path / "run")],
        capture_output=True, text=True, timeout=60, check=False,
    )  # fmt: skip
    assert done.returncode == 2
    assert "bad.parm: FS_GCS_TIMEOUT: outside [2, 120]" in done.stderr
    assert not (tmp_path / "run").exists()
