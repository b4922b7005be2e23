"""The run's time series, one CSV per vessel, for offline and real-time runs alike.

Columns: ``BASE_COLUMNS`` for every vessel (truth, control point, applied commands, saturation,
distance to the nearest obstacle), then the run's per-vessel extras (the autopilot's mode in a
networked run), then for followers ``PAIR_COLUMNS`` (true distance and bearing to the leader)
and the run's per-follower extras (the controller's diagnostics offline). Blocks are appended as
they come; every truth sample is also kept for the summary.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import numpy.typing as npt

from sitl.scenario import World
from sitl.summary import control_points, obstacle_distances
from usvlink.resources import Closing
from usvlink.rundir import SeriesWriter, timeseries_path

BASE_COLUMNS = [
    "t_s",
    "x_m",
    "y_m",
    "psi_rad",
    "u_mps",
    "v_mps",
    "r_radps",
    "xbar_m",
    "ybar_m",
    "tau_u_n",
    "tau_r_nm",
    "saturated",
    "l_ob_true_m",
]
PAIR_COLUMNS = ["l_true_m", "theta_true_rad"]
AUTOPILOT_COLUMNS = ["mode", "armed", "failsafe"]

Array = npt.NDArray[np.float64]


class Recorder(Closing):
    """Per-vessel time series of one run, written block by block, and the truth it saw."""

    def __init__(
        self,
        world: World,
        out_dir: Path | None,
        vessel_extra: list[str] | None = None,
        follower_extra: list[str] | None = None,
    ) -> None:
        self.world = world
        self.vessel_extra = list(vessel_extra or [])
        self.follower_extra = list(follower_extra or [])
        fleet = world.fleet
        self._leader_row = {
            i: fleet.index_of(v.follower.leader_id)
            for i, v in enumerate(fleet.vessels)
            if v.follower is not None
        }
        self._follower_slot = {i: f for f, i in enumerate(sorted(self._leader_row))}
        self._t: list[Array] = []
        self._truth: list[Array] = []
        self._applied: list[Array] = []
        self._writers: list[SeriesWriter] = []
        if out_dir is not None:
            for i, v in enumerate(fleet.vessels):
                cols = [*BASE_COLUMNS, *self.vessel_extra]
                if i in self._leader_row:
                    cols += [*PAIR_COLUMNS, *self.follower_extra]
                self._writers.append(SeriesWriter(timeseries_path(out_dir, v.id), cols))

    def append(
        self,
        t_s: Array,
        truth: Array,
        applied: Array,
        saturated: Array,
        vessel_extra: Array | None = None,
        follower_extra: Array | None = None,
    ) -> None:
        """One block: ``t_s`` (m,), ``truth`` (m, n, 6), ``applied`` (m, n, 2), ``saturated``
        (m, n), ``vessel_extra`` (m, n, k), ``follower_extra`` (m, n_followers, k)."""
        if len(t_s) == 0:
            return
        self._t.append(np.asarray(t_s, dtype=float))
        self._truth.append(truth)
        self._applied.append(np.asarray(applied, dtype=float))
        if not self._writers:
            return
        xb, yb = control_points(self.world, truth)
        obs = obstacle_distances(self.world, xb, yb)
        nearest = obs.min(axis=2) if obs.shape[2] else np.full(xb.shape, np.nan)
        for i, writer in enumerate(self._writers):
            cols = [t_s, *(truth[:, i, c] for c in range(6)), xb[:, i], yb[:, i]]
            cols += [applied[:, i, 0], applied[:, i, 1], saturated[:, i], nearest[:, i]]
            if vessel_extra is not None:
                cols += [vessel_extra[:, i, c] for c in range(vessel_extra.shape[2])]
            if i in self._leader_row:
                j = self._leader_row[i]
                cols.append(np.hypot(xb[:, j] - xb[:, i], yb[:, j] - yb[:, i]))
                cols.append(np.arctan2(yb[:, j] - yb[:, i], xb[:, j] - xb[:, i]))
                if follower_extra is not None:
                    f = self._follower_slot[i]
                    cols += [follower_extra[:, f, c] for c in range(follower_extra.shape[2])]
            writer.append(np.column_stack(cols))

    @property
    def samples(self) -> int:
        return sum(len(t) for t in self._t)

    def history(self) -> tuple[Array, Array, Array]:
        """Every recorded (t_s, truth, applied) so far."""
        if not self._t:
            n = len(self.world.vessels)
            return np.zeros(0), np.zeros((0, n, 6)), np.zeros((0, n, 2))
        return np.concatenate(self._t), np.concatenate(self._truth), np.concatenate(self._applied)

    def close(self) -> None:
        for w in self._writers:
            w.close()
