"""The run directory: the contract between whatever runs a fleet and the tools that read it.

DIR/scenario.toml        the scenario file as run
DIR/scenario.json        the resolved scenario (every default filled in)
DIR/vessel-<id>.csv      time series of one vessel, one header row, SI units and radians
DIR/vessel-<id>.tlog     MAVLink log of one vessel (networked runs)
DIR/summary.json         constraint and accuracy figures computed from truth
DIR/figures/*.png        written by ``usvlink report``
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from usvlink.errors import RunDirectoryError
from usvlink.scenario import Scenario, load_scenario

SUMMARY = "summary.json"
SCENARIO_TOML = "scenario.toml"
SCENARIO_JSON = "scenario.json"
FIGURES = "figures"


def timeseries_path(run_dir: Path, vessel_id: int) -> Path:
    return run_dir / f"vessel-{vessel_id}.csv"


def tlog_path(run_dir: Path, vessel_id: int) -> Path:
    return run_dir / f"vessel-{vessel_id}.tlog"


def write_timeseries(path: Path, columns: list[str], data: npt.NDArray[np.float64]) -> None:
    """CSV with one header row; full double precision is not needed, 9 significant digits are."""
    if data.shape[1] != len(columns):
        raise ValueError(f"{len(columns)} columns named for {data.shape[1]} in the data")
    np.savetxt(path, data, delimiter=",", fmt="%.9g", header=",".join(columns), comments="")


def read_timeseries(path: Path) -> dict[str, npt.NDArray[np.float64]]:
    """Columns of a time series by name."""
    try:
        with path.open(encoding="utf-8") as fh:
            header = fh.readline().strip().split(",")
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except (OSError, ValueError) as exc:
        raise RunDirectoryError(f"{path}: cannot read time series: {exc}") from exc
    if data.shape[1] != len(header):
        raise RunDirectoryError(f"{path}: {len(header)} header names for {data.shape[1]} columns")
    return {name: data[:, k] for k, name in enumerate(header)}


def _jsonable(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _jsonable(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, tuple) and hasattr(value, "_asdict"):
        return {k: _jsonable(v) for k, v in value._asdict().items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_scenario(run_dir: Path, scenario: Scenario) -> None:
    if scenario.source:
        (run_dir / SCENARIO_TOML).write_text(
            Path(scenario.source).read_text(encoding="utf-8"), encoding="utf-8"
        )
    (run_dir / SCENARIO_JSON).write_text(
        json.dumps(_jsonable(scenario), indent=2) + "\n", encoding="utf-8"
    )


def write_summary(run_dir: Path, summary: dict[str, Any]) -> None:
    tmp = run_dir / (SUMMARY + ".tmp")
    tmp.write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    tmp.replace(run_dir / SUMMARY)


def read_summary(run_dir: Path) -> dict[str, Any]:
    try:
        data: dict[str, Any] = json.loads((run_dir / SUMMARY).read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise RunDirectoryError(f"{run_dir / SUMMARY}: {exc}") from exc
    return data


def read_scenario(run_dir: Path) -> Scenario:
    path = run_dir / SCENARIO_TOML
    if not path.exists():
        raise RunDirectoryError(f"{path}: missing; is {run_dir} a run directory?")
    return load_scenario(path)
