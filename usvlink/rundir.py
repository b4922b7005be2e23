"""The run directory: the contract between whatever runs a fleet and the tools that read it.

DIR/scenario.toml        the scenario file as run
DIR/scenario.json        the resolved scenario (every default filled in)
DIR/obstacles.csv        the world's obstacles (id, north, east, radius), as the simulator had them
DIR/vessel-<id>.csv      time series of one vessel, one header row, SI units and radians
DIR/vessel-<id>.tlog     MAVLink log of one vessel's own link, both ways (networked runs)
DIR/gcs.tlog             MAVLink log of the fleet GCS stream, every vessel, both ways
DIR/summary.json         constraint and accuracy figures computed from truth
DIR/figures/*.png        written by ``usvlink report``
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from usvlink.errors import RunDirectoryError
from usvlink.resources import Closing
from usvlink.scenario import Scenario, load_scenario

SUMMARY = "summary.json"
SCENARIO_TOML = "scenario.toml"
SCENARIO_JSON = "scenario.json"
OBSTACLES = "obstacles.csv"
OBSTACLE_COLUMNS = ["id", "north_m", "east_m", "radius_m"]
FIGURES = "figures"


def create_run_directory(run_dir: Path) -> None:
    """Make the run directory (and its parents); one clear error when it cannot be written."""
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
        probe = run_dir / ".write-test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise RunDirectoryError(
            f"{run_dir}: cannot write the run directory: {exc.strerror or exc}"
        ) from exc


def timeseries_path(run_dir: Path, vessel_id: int) -> Path:
    return run_dir / f"vessel-{vessel_id}.csv"


def tlog_path(run_dir: Path, vessel_id: int) -> Path:
    """The tlog of a vessel's own link (its companion's, and any peer on that port)."""
    return run_dir / f"vessel-{vessel_id}.tlog"


def sample_log_path(run_dir: Path, vessel_id: int) -> Path:
    """A follower's companion's record of its control samples (``usvlink.companion.samplelog``)."""
    return run_dir / f"samples-{vessel_id}.csv"


#: the setpoint record's columns: the sample a setpoint answers, the step it acted from
SETPOINT_LOG_COLUMNS = ("sample_ms", "acted_ms")


def setpoint_log_path(run_dir: Path, vessel_id: int) -> Path:
    """The simulated autopilot's record of when each of its companion's setpoints acted."""
    return run_dir / f"setpoints-{vessel_id}.csv"


#: the output record's columns: from which ms on, who set the vessel's force and moment
#: (``sitl.autopilot.vehicle.OutputSource``), one row at each change
OUTPUT_LOG_COLUMNS = ("t_ms", "source")


def output_log_path(run_dir: Path, vessel_id: int) -> Path:
    """The simulated autopilot's record of who set its actuators, and from when."""
    return run_dir / f"outputs-{vessel_id}.csv"


def gcs_tlog_path(run_dir: Path) -> Path:
    """The tlog of the fleet GCS stream: one link, every vessel on it."""
    return run_dir / "gcs.tlog"


class SeriesWriter(Closing):
    """A CSV time series written block by block (9 significant digits), flushed per block."""

    def __init__(self, path: Path, columns: list[str]) -> None:
        self.path = path
        self.columns = columns
        self._fh = path.open("w", encoding="utf-8", newline="")
        self._fh.write(",".join(columns) + "\n")
        self._fh.flush()
        self.rows = 0

    def append(self, block: npt.NDArray[np.float64]) -> None:
        if block.ndim != 2 or block.shape[1] != len(self.columns):
            raise ValueError(f"{len(self.columns)} columns named for a block of {block.shape}")
        if len(block):
            np.savetxt(self._fh, block, delimiter=",", fmt="%.9g")
            self._fh.flush()
            self.rows += len(block)

    def close(self) -> None:
        self._fh.close()


class RowLog(Closing):
    """Rows of a CSV time series kept until ``flush``: the file is made at the first flush
    with rows (none, no file), and with no ``path`` nothing is kept."""

    def __init__(self, path: Path | None, columns: tuple[str, ...]) -> None:
        self.path = path
        self.columns = columns
        self._rows: list[tuple[float, ...]] = []
        self._writer: SeriesWriter | None = None

    def add(self, *row: float) -> None:
        if self.path is not None:
            self._rows.append(row)

    def flush(self) -> None:
        if not self._rows or self.path is None:
            return
        if self._writer is None:
            self._writer = SeriesWriter(self.path, list(self.columns))
        self._writer.append(np.array(self._rows, dtype=float))
        self._rows = []

    def close(self) -> None:
        try:
            self.flush()
        finally:
            if self._writer is not None:
                self._writer.close()


def write_timeseries(path: Path, columns: list[str], data: npt.NDArray[np.float64]) -> None:
    """A whole time series at once."""
    with SeriesWriter(path, columns) as writer:
        writer.append(data)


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


def json_ready(value: Any) -> Any:
    """JSON has no inf or nan: write them as null."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: json_ready(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_ready(v) for v in value]
    return value


def write_scenario(run_dir: Path, source: str, resolved: dict[str, Any]) -> None:
    """The scenario file as run (``source``, when there is one) and its resolved form."""
    if source:
        (run_dir / SCENARIO_TOML).write_text(
            Path(source).read_text(encoding="utf-8"), encoding="utf-8"
        )
    (run_dir / SCENARIO_JSON).write_text(
        json.dumps(json_ready(resolved), indent=2) + "\n", encoding="utf-8"
    )


def write_obstacles(run_dir: Path, table: npt.NDArray[np.float64], ids: list[int]) -> None:
    """Rows (north_m, east_m, radius_m) of the world's obstacles with their ids."""
    data = np.column_stack([np.array(ids, dtype=float).reshape(-1, 1), table.reshape(-1, 3)])
    write_timeseries(run_dir / OBSTACLES, OBSTACLE_COLUMNS, data)


def read_obstacles(run_dir: Path) -> dict[str, npt.NDArray[np.float64]]:
    """The obstacles a run had, by column (empty columns where the run wrote none)."""
    path = run_dir / OBSTACLES
    if not path.exists() or path.stat().st_size <= len(",".join(OBSTACLE_COLUMNS)) + 1:
        return {name: np.zeros(0) for name in OBSTACLE_COLUMNS}
    return read_timeseries(path)


def write_summary(run_dir: Path, summary: dict[str, Any]) -> None:
    tmp = run_dir / (SUMMARY + ".tmp")
    tmp.write_text(json.dumps(json_ready(summary), indent=2) + "\n", encoding="utf-8")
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
