"""Paper-style figures of a run directory (matplotlib, headless).

Each as .png and .svg:

trajectories      formation tracking result with the obstacle and its R_m circles (Fig. 3a/4a)
obstacle_distance l_ib over time with R_m (Fig. 3b/4b)
pair_distances    each l_ij with R_m and L (Fig. 3c-d/4c-d)
formation_errors  e_ij,1 inside (-rhoL, rhoU) and e_ij,2 inside +-rho_2 (Fig. 5); networked runs
                  from the companions' diagnostics (DIR/diag-<id>.csv)
control_inputs    tau_u [N] and tau_r [N m] per follower, on axes of their own (Fig. 6)
link_ages         leader state age per follower, and the companion's latency (networked) or the
                  modelled actuation delay (offline)

Every axis names its quantity and unit, symbols in maths text, legends outside the data.
"""

from __future__ import annotations

import logging
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import numpy.typing as npt
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from usvlink.rundir import (
    FIGURES,
    read_obstacles,
    read_scenario,
    read_timeseries,
    timeseries_path,
)
from usvlink.scenario import Scenario

log = logging.getLogger(__name__)
Series = dict[str, npt.NDArray[np.float64]]


def _load(run_dir: Path, scenario: Scenario) -> dict[int, Series]:
    return {v.id: read_timeseries(timeseries_path(run_dir, v.id)) for v in scenario.vessels}


def _legend_outside(ax: Axes) -> None:
    """The legend to the right of the axes, off the data."""
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small", borderaxespad=0.0)


def _pair(v_id: int, leader_id: int) -> str:
    return f"{v_id}{leader_id}"


def trajectories(
    scenario: Scenario, data: dict[int, Series], obstacles: Series | None = None
) -> Figure:
    fig, ax = plt.subplots(figsize=(9, 6), layout="constrained")
    for v in scenario.vessels:
        s = data[v.id]
        # NED: plot east (y) to the right and north (x) up, as a chart.
        ax.plot(s["ybar_m"], s["xbar_m"], label=f"vessel {v.id} ({v.role})")
        ax.plot(s["ybar_m"][0], s["xbar_m"][0], "o", color=ax.lines[-1].get_color())
    ax.plot([], [], "o", color="0.4", label="start")
    radii = sorted({f.min_separation_m for f in scenario.followers})
    obs = obstacles or {"north_m": np.zeros(0), "east_m": np.zeros(0), "radius_m": np.zeros(0)}
    for k, (north, east, radius) in enumerate(
        zip(obs["north_m"], obs["east_m"], obs["radius_m"], strict=True)
    ):
        ax.plot(east, north, "kx", markersize=10, label="obstacle" if k == 0 else None)
        for j, r in enumerate(radii):
            label = f"$R_m$ = {r:g} m about it" if k == 0 and j == 0 else None
            circle = Circle((east, north), radius + r, fill=False, ls="--", color="k", label=label)
            ax.add_patch(circle)
    ax.set_xlabel("east $y$ [m]")
    ax.set_ylabel("north $x$ [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    _legend_outside(ax)
    ax.set_title(f"{scenario.name}: formation tracking (control points)")
    return fig


def obstacle_distance(scenario: Scenario, data: dict[int, Series]) -> Figure:
    fig, ax = plt.subplots(figsize=(9, 4), layout="constrained")
    for v in scenario.followers:
        assert v.follower is not None
        s = data[v.id]
        line = ax.plot(s["t_s"], s["l_ob_true_m"], label=f"$l_{{{v.id},b}}$")[0]
        ax.axhline(
            v.follower.min_separation_m, ls="--", color=line.get_color(), lw=0.8,
            label=f"$R_m$ of vessel {v.id}",
        )  # fmt: skip
    ax.set_xlabel("time $t$ [s]")
    ax.set_ylabel("distance to the nearest obstacle $l_{i,b}$ [m]")
    ax.set_ylim(bottom=0.0)
    ax.grid(True, alpha=0.3)
    _legend_outside(ax)
    ax.set_title("obstacle distance")
    return fig


def pair_distances(scenario: Scenario, data: dict[int, Series]) -> Figure:
    followers = scenario.followers
    fig, axes = plt.subplots(
        len(followers), 1, figsize=(9, 2.4 * len(followers)), sharex=True, layout="constrained"
    )
    axes = np.atleast_1d(axes)
    for ax, v in zip(axes, followers, strict=True):
        f = v.follower
        assert f is not None
        s = data[v.id]
        ij = _pair(v.id, f.leader_id)
        ax.plot(s["t_s"], s["l_true_m"], label=f"$l_{{{ij}}}$")
        ax.axhline(f.min_separation_m, color="r", ls="--", label="$R_m$")
        ax.axhline(f.comm_range_m, color="m", ls="--", label="$L$")
        ax.axhline(f.desired_distance_m, color="k", ls=":", lw=0.8, label="$l_r$")
        ax.set_ylabel(f"distance $l_{{{ij}}}$ [m]")
        ax.grid(True, alpha=0.3)
        _legend_outside(ax)
    axes[-1].set_xlabel("time $t$ [s]")
    fig.suptitle("distances between follower and leader control points")
    return fig


def formation_errors(scenario: Scenario, data: dict[int, Series]) -> Figure:
    """e_ij,1 inside (-rho^L, rho^U) per follower, then every e_ij,2 inside +-rho_2. ``data``:
    per follower the columns e1, e2, rho_upper_m, rho_lower_m, rho2 and t_s (a vessel's time
    series offline, its companion's diagnostics networked)."""
    followers = [v for v in scenario.followers if v.id in data]
    fig, axes = plt.subplots(
        len(followers) + 1, 1, figsize=(9, 2.4 * (len(followers) + 1)), sharex=True,
        layout="constrained",
    )  # fmt: skip
    axes = np.atleast_1d(axes)
    for ax, v in zip(axes, followers, strict=False):
        f = v.follower
        assert f is not None
        s = data[v.id]
        ij = _pair(v.id, f.leader_id)
        ax.plot(s["t_s"], s["e1"], label=f"$e_{{{ij},1}}$")
        ax.plot(s["t_s"], s["rho_upper_m"], "r--", lw=0.8, label=r"$\rho^U$")
        ax.plot(s["t_s"], -s["rho_lower_m"], "b--", lw=0.8, label=r"$-\rho^L$")
        ax.set_ylabel(f"distance error $e_{{{ij},1}}$ [m]")
        ax.grid(True, alpha=0.3)
        _legend_outside(ax)
    ax = axes[-1]
    for v in followers:
        f = v.follower
        assert f is not None
        s = data[v.id]
        ij = _pair(v.id, f.leader_id)
        line = ax.plot(s["t_s"], s["e2"], label=f"$e_{{{ij},2}}$")[0]
        ax.plot(s["t_s"], s["rho2"], ls="--", lw=0.7, color=line.get_color())
        ax.plot(s["t_s"], -s["rho2"], ls="--", lw=0.7, color=line.get_color())
    ax.plot([], [], "k--", lw=0.7, label=r"$\pm\rho_2$")
    ax.set_ylabel("bearing error $e_{ij,2}$ [rad]")
    ax.set_ylim(-np.pi, np.pi)
    ax.set_xlabel("time $t$ [s]")
    ax.grid(True, alpha=0.3)
    _legend_outside(ax)
    fig.suptitle("formation errors inside their funnels")
    return fig


def control_inputs(scenario: Scenario, data: dict[int, Series]) -> Figure:
    """One row per follower; surge force and yaw moment on axes of their own (N, N m)."""
    followers = scenario.followers
    fig, axes = plt.subplots(
        len(followers), 2, figsize=(11, 2.4 * len(followers)), sharex=True, squeeze=False,
        layout="constrained",
    )  # fmt: skip
    for (au, ar), v in zip(axes, followers, strict=True):
        s = data[v.id]
        au.plot(s["t_s"], s["tau_u_n"], color="C0")
        au.axhline(v.max_surge_force_n, color="r", ls=":", lw=0.8)
        au.axhline(-v.max_surge_force_n, color="r", ls=":", lw=0.8)
        au.set_ylabel(f"surge force $\\tau_{{{v.id},u}}$ [N]")
        ar.plot(s["t_s"], s["tau_r_nm"], color="C1")
        ar.axhline(v.max_yaw_moment_nm, color="r", ls=":", lw=0.8)
        ar.axhline(-v.max_yaw_moment_nm, color="r", ls=":", lw=0.8)
        ar.set_ylabel(f"yaw moment $\\tau_{{{v.id},r}}$ [N m]")
        for ax in (au, ar):
            ax.set_yscale("symlog", linthresh=10.0)
            ax.grid(True, alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time $t$ [s]")
    fig.suptitle("control inputs applied (symlog above 10; dotted: actuator limits)")
    return fig


def link_ages(run_dir: Path, scenario: Scenario, data: dict[int, Series]) -> Figure | None:
    """Age of the leader state each follower had, and the delay from its sample to its command:
    a networked run's from its companions' diagnostics (DIR/diag-<id>.csv, the telemetry-to-
    setpoint latency measured), an offline run's from its time series (the comms model's ages,
    the modelled actuation delay)."""
    diag = {v.id: run_dir / f"diag-{v.id}.csv" for v in scenario.followers}
    networked = {k: read_timeseries(p) for k, p in diag.items() if p.exists()}
    offline = {v.id: data[v.id] for v in scenario.followers if "leader_age_s" in data[v.id]}
    series = networked or offline
    if not series:
        return None
    fig, (ax, bx) = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True, layout="constrained")
    for vid, d in series.items():
        ax.plot(d["t_s"], d["leader_age_s"] * 1e3, label=f"vessel {vid}")
        if networked:
            bx.plot(d["t_s"], d["latency_ms_p99"], label=f"vessel {vid} p99")
            bx.plot(d["t_s"], d["latency_ms_p50"], ls=":", color=bx.lines[-1].get_color())
        else:
            bx.plot(d["t_s"], d["actuation_delay_s"] * 1e3, label=f"vessel {vid}")
    ax.axhline(scenario.companion.leader_max_age_s * 1e3, color="r", ls="--", label="max age")
    ax.set_ylabel("leader state age [ms]")
    ax.set_ylim(bottom=0.0)
    _legend_outside(ax)
    ax.grid(True, alpha=0.3)
    if networked:
        bx.plot([], [], "k:", label="p50")
        bx.set_ylabel("telemetry to setpoint [ms]")
        bx.set_xlabel("time $t$ [s] (telemetry clock)")
        fig.suptitle("links: leader state age and companion latency")
    else:
        bx.set_ylabel("sample to command acting [ms]")
        bx.set_xlabel("time $t$ [s]")
        fig.suptitle("links (offline, modelled): leader state age and actuation delay")
    bx.set_ylim(bottom=0.0)
    _legend_outside(bx)
    bx.grid(True, alpha=0.3)
    return fig


def diagnostics_series(run_dir: Path, scenario: Scenario) -> dict[int, Series]:
    """Each follower's formation errors and funnels as its companion reported them
    (``DIR/diag-<id>.csv`` of a networked run), where they were recorded."""
    out: dict[int, Series] = {}
    for v in scenario.followers:
        path = run_dir / f"diag-{v.id}.csv"
        if path.exists():
            d = read_timeseries(path)
            if all(c in d for c in NEEDS["formation_errors"]) and len(d["t_s"]):
                out[v.id] = d
    return out


#: Columns a figure needs in every follower's time series (offline runs carry the controller's
#: diagnostics; a networked run's simulator records truth only).
NEEDS = {"formation_errors": ("e1", "e2", "rho_upper_m", "rho_lower_m", "rho2")}

FIGURE_BUILDERS = {
    "trajectories": trajectories,
    "obstacle_distance": obstacle_distance,
    "pair_distances": pair_distances,
    "formation_errors": formation_errors,
    "control_inputs": control_inputs,
}

#: Every figure a run with the data writes, offline and networked alike
FIGURE_NAMES = (*FIGURE_BUILDERS, "link_ages")


def build_figures(run_dir: Path) -> list[tuple[str, Figure]]:
    """Every figure a run directory has the data for, by name (open: close them). A networked
    run's formation errors come from its companions' diagnostics."""
    scenario = read_scenario(run_dir)
    data = _load(run_dir, scenario)
    obstacles = read_obstacles(run_dir)
    figures: list[tuple[str, Figure]] = []
    for name, build in FIGURE_BUILDERS.items():
        if name == "obstacle_distance" and not len(obstacles["id"]):
            continue
        if build is trajectories:
            figures.append((name, trajectories(scenario, data, obstacles)))
            continue
        needs = NEEDS.get(name, ())
        missing = [c for v in scenario.followers for c in needs if c not in data[v.id]]
        source = data
        if missing and name == "formation_errors":
            source = diagnostics_series(run_dir, scenario)
            missing = [] if source else missing
        if missing:
            log.info(
                "%s: skipped, the time series have no %s", name, ", ".join(sorted(set(missing)))
            )
            continue
        figures.append((name, build(scenario, source)))
    links = link_ages(run_dir, scenario, data)
    if links is not None:
        figures.append(("link_ages", links))
    return figures


def write_report(run_dir: Path, dpi: int = 110) -> list[Path]:
    """Write every figure of a run directory under DIR/figures, each as PNG and SVG; returns
    the PNG paths."""
    out = run_dir / FIGURES
    out.mkdir(exist_ok=True)
    written = []
    for name, fig in build_figures(run_dir):
        path = out / f"{name}.png"
        fig.savefig(path, dpi=dpi)
        fig.savefig(out / f"{name}.svg")
        plt.close(fig)
        written.append(path)
        log.info("wrote %s", path)
    return written
