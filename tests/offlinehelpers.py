"""Comparing a networked run directory with an offline record, row by row."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from usvlink.rundir import read_timeseries


def assert_rows_are_offline(world: Any, r: Any, networked: Path, applied_lag: int) -> None:
    """Every follower's pose, velocities and applied force and moment in the networked run's
    rows from the start are the offline record's, to the 9 digits the CSV keeps; the networked
    forces ``applied_lag`` rows behind the offline ones."""
    start = float(json.loads((networked / "summary.json").read_text())["summary_from_s"])
    columns = ("x_m", "y_m", "psi_rad", "u_mps", "v_mps", "r_radps")
    for f in world.fleet.followers:
        row = world.fleet.index_of(f.id)
        net = read_timeseries(networked / f"vessel-{f.id}.csv")
        keep = net["t_s"] >= start - 1e-9
        assert keep.sum() == r.t_s.size
        for c, name in enumerate(columns):
            offline = np.array([float(f"{v:.9g}") for v in r.truth[:, row, c]])
            differ = np.flatnonzero(net[name][keep] != offline)
            assert differ.size == 0, (f.id, name, float(r.t_s[differ[0]]))
        for c, name in enumerate(("tau_u_n", "tau_r_nm")):
            applied = r.applied[: r.t_s.size - applied_lag, row, c]
            offline = np.array([float(f"{v:.9g}") for v in applied])
            assert np.array_equal(net[name][keep][applied_lag:], offline), (f.id, name)
