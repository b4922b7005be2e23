"""The map of a sweep directory (``sitl sweep``): where the claims hold, where they break.

margin-<a>-<b>.png/.svg  each pair of grid axes: the worst margin over seeds and other axes,
                         broken cells marked, the held/broken boundary drawn
margin-<a>.png/.svg      each axis: every run's worst margin against the value, the seeds'
                         spread (min..max) per value of a grid axis
report.md                counts, and the worst runs with the command that reproduces each

The worst margin of a run is the smallest of l - R_m and L - l over its pairs and l_ob - R_m
over its obstacle clearances, in metres: negative when a bound was crossed. Reads files only.
"""

from __future__ import annotations

import csv
import json
import math
import re
from collections import defaultdict
from itertools import combinations
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from usvlink.errors import RunDirectoryError

WORST_RUNS = 10


def reproduce_command(base_path: str, changes: dict[str, Any], out: str) -> str:
    """The ``sitl offline`` command line that runs one point of a campaign again."""
    sets = " ".join(f"--set {k}={toml_value(v)}" for k, v in changes.items())
    return f"sitl offline {base_path} --out {out} {sets}"


def toml_value(value: Any) -> str:
    """A value as ``--set`` reads it (a TOML value)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return json.dumps(value)


def _slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9]+", "_", name).strip("_")


def load_sweep(sweep_dir: Path) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """The campaign as run and its rows (numbers parsed)."""
    try:
        campaign = json.loads((sweep_dir / "campaign.json").read_text(encoding="utf-8"))
        with (sweep_dir / "runs.csv").open(newline="", encoding="utf-8") as fh:
            raw = list(csv.DictReader(fh))
    except (OSError, ValueError) as exc:
        raise RunDirectoryError(f"{sweep_dir}: not a sweep directory ({exc})") from exc
    rows = []
    for r in raw:
        row: dict[str, Any] = dict(r)
        for key in (*campaign["axes"], "worst_margin_m", "obstacle_margin_m", "final_error_m"):
            row[key] = _number(r.get(key, ""))
        row["held"] = r.get("constraints_held") == "True"
        rows.append(row)
    return campaign, rows


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        return math.nan


def grid_axes(campaign: dict[str, Any]) -> list[str]:
    """Axes of the grid (listed values or a range) with more than one value."""
    out = []
    for axis in campaign["campaign"].get("axis", []):
        values = axis.get("values")
        n = len(values) if values is not None else axis["range"]["num"]
        if n > 1:
            out.append(axis["keys"][0])
    return out


def random_axes(campaign: dict[str, Any]) -> list[str]:
    section = campaign["campaign"].get("random") or {}
    return [a["keys"][0] for a in section.get("axis", [])]


def heatmap(rows: list[dict[str, Any]], a: str, b: str) -> Figure:
    """Worst margin over everything else, per (a, b) cell; broken cells crossed; the boundary
    (margin 0) drawn between cells."""
    xs = sorted({r[a] for r in rows if not math.isnan(r[a])})
    ys = sorted({r[b] for r in rows if not math.isnan(r[b])})
    grid = np.full((len(ys), len(xs)), np.nan)
    held = np.ones_like(grid, dtype=bool)
    for r in rows:
        if math.isnan(r[a]) or math.isnan(r[b]):
            continue
        i, j = ys.index(r[b]), xs.index(r[a])
        m = r["worst_margin_m"]
        if not math.isnan(m):
            grid[i, j] = m if math.isnan(grid[i, j]) else min(grid[i, j], m)
        held[i, j] &= bool(r["held"])
    fig, ax = plt.subplots(figsize=(7.5, 5.5))
    limit = float(np.nanmax(np.abs(grid))) if np.isfinite(grid).any() else 1.0
    image = ax.imshow(grid, origin="lower", cmap="RdBu", vmin=-limit, vmax=limit, aspect="auto")
    for i in range(len(ys)):
        for j in range(len(xs)):
            text = "n/a" if math.isnan(grid[i, j]) else f"{grid[i, j]:+.2f}"
            ax.text(j, i, text + ("" if held[i, j] else "\nbroken"), ha="center", va="center",
                    fontsize=7)  # fmt: skip
    if len(xs) > 1 and len(ys) > 1 and np.isfinite(grid).all():
        ax.contour(np.arange(len(xs)), np.arange(len(ys)), grid, levels=[0.0], colors="k",
                   linewidths=2)  # fmt: skip
    ax.set_xticks(range(len(xs)), [f"{x:g}" for x in xs])
    ax.set_yticks(range(len(ys)), [f"{y:g}" for y in ys])
    ax.set_xlabel(a)
    ax.set_ylabel(b)
    ax.set_title("worst margin to a bound [m] (black line: held/broken boundary)")
    fig.colorbar(image, ax=ax, label="worst margin [m]")
    fig.tight_layout()
    return fig


def margin_against(rows: list[dict[str, Any]], a: str, grid: bool) -> Figure:
    """Every run's worst margin against the value of ``a``; for a grid axis the seeds' spread
    (min..max) and median per value."""
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    ok = [r for r in rows if not math.isnan(r[a]) and not math.isnan(r["worst_margin_m"])]
    for held, colour, label in ((True, "tab:blue", "held"), (False, "tab:red", "broken")):
        pts = [(r[a], r["worst_margin_m"]) for r in ok if r["held"] == held]
        if pts:
            x, y = zip(*pts, strict=True)
            ax.plot(x, y, ".", color=colour, alpha=0.5, label=label)
    if grid and ok:
        by_value: dict[float, list[float]] = defaultdict(list)
        for r in ok:
            by_value[r[a]].append(r["worst_margin_m"])
        xs = sorted(by_value)
        lo = [min(by_value[x]) for x in xs]
        hi = [max(by_value[x]) for x in xs]
        med = [float(np.median(by_value[x])) for x in xs]
        ax.fill_between(xs, lo, hi, color="tab:grey", alpha=0.25, label="spread over runs")
        ax.plot(xs, med, "-", color="k", label="median")
    ax.axhline(0.0, color="k", lw=0.8, ls="--")
    ax.set_xlabel(a)
    ax.set_ylabel("worst margin to a bound [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")
    fig.tight_layout()
    return fig


def worst_runs(
    campaign: dict[str, Any], rows: list[dict[str, Any]], n: int = WORST_RUNS
) -> list[dict[str, Any]]:
    """The ``n`` runs of smallest worst margin (failed runs first), with their commands."""
    points = {p["run_id"]: p for p in campaign["points"]}

    def key(r: dict[str, Any]) -> float:
        return -math.inf if r.get("status") != "ok" else r["worst_margin_m"]

    out = []
    for r in sorted(rows, key=key)[:n]:
        p = points.get(r["run_id"])
        cmd = (
            reproduce_command(campaign["scenario"], p["changes"], f"runs/repro-{r['run_id']}")
            if p
            else ""
        )
        out.append({**r, "command": cmd})
    return out


def report_text(campaign: dict[str, Any], rows: list[dict[str, Any]]) -> str:
    ok = [r for r in rows if r.get("status") == "ok"]
    held = sum(r["held"] for r in ok)
    failed = len(rows) - len(ok)
    lines = [
        f"# Sweep {campaign['name']}",
        "",
        f"Base scenario `{campaign['scenario']}`; {len(campaign['points'])} points, "
        f"{len(rows)} run: {held} held, {len(ok) - held} broken, {failed} failed.",
        "",
    ]
    if ok:
        worst = min(r["worst_margin_m"] for r in ok)
        lines += [f"Worst margin over the held and broken runs: {worst:+.3f} m.", ""]
    lines += [
        "## Worst runs",
        "",
        "| run | values | seed | status | worst margin m | bounds crossed |",
        "| --- | --- | ---: | --- | ---: | --- |",
    ]
    cmds = []
    for r in worst_runs(campaign, rows):
        values = ", ".join(f"{a} = {r[a]:g}" for a in campaign["axes"] if not math.isnan(r[a]))
        status = r.get("status", "")
        if status == "ok":
            status = "held" if r["held"] else "BROKEN"
        else:
            status = f"failed: {r.get('error', '')}"
        lines.append(
            f"| {r['run_id']} | {values} | {r['seed']} | {status} | {r['worst_margin_m']:+.3f} | "
            f"{r.get('violations', '')} |"
        )
        cmds.append(f"{r['run_id']}: {r['command']}")
    lines += ["", "Each reproduces with:", "", "```sh", *cmds, "```", ""]
    return "\n".join(lines)


def write_sweep_report(sweep_dir: Path, dpi: int = 110) -> list[Path]:
    """Every figure and report.md of a sweep directory; the paths written."""
    campaign, rows = load_sweep(sweep_dir)
    written: list[Path] = []
    grid = grid_axes(campaign)

    def save(fig: Figure, name: str) -> None:
        for ext in ("png", "svg"):
            path = sweep_dir / f"{name}.{ext}"
            fig.savefig(path, dpi=dpi)
            written.append(path)
        plt.close(fig)

    for a, b in combinations(grid, 2):
        save(heatmap(rows, a, b), f"margin-{_slug(a)}-{_slug(b)}")
    for a in grid:
        save(margin_against(rows, a, grid=True), f"margin-{_slug(a)}")
    for a in random_axes(campaign):
        save(margin_against(rows, a, grid=False), f"margin-{_slug(a)}")
    report = sweep_dir / "report.md"
    report.write_text(report_text(campaign, rows), encoding="utf-8")
    written.append(report)
    return written
