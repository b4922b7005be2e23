"""``sitl``: the simulator's command line."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from usvlink._cli import run
from usvlink.scenario import load_scenario


@contextmanager
def progress_bar(enabled: bool, label: str) -> Iterator[object]:
    """A rich progress bar over simulated time on a terminal; nothing otherwise."""
    if not enabled:
        yield None
        return
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        TextColumn("{task.completed:.0f}/{task.total:.0f} s simulated"),
        TimeElapsedColumn(),
        transient=True,
    ) as bar:
        task = bar.add_task(label, total=1.0)

        def update(t_s: float, total_s: float) -> None:
            bar.update(task, completed=t_s, total=total_s)

        yield update


def _offline(args: argparse.Namespace) -> int:
    from sitl.offline import run_offline

    scenario = load_scenario(args.config)
    out = Path(args.out)
    show = sys.stderr.isatty() and not args.quiet
    with progress_bar(show, scenario.name) as update:
        summary = run_offline(scenario, out, update)  # type: ignore[arg-type]
    print(format_summary(summary))
    print(f"run directory: {out}")
    return 0


def format_summary(summary: dict[str, Any]) -> str:
    """A few human lines from a summary.json dict."""
    rate = float(summary["control_rate_hz"])
    held = "held" if summary["constraints_held"] else "VIOLATED"
    lines = [f"{summary['scenario']} ({summary['mode']}, {summary['duration_s']:.0f} s): {held}"]
    for key, p in summary["pairs"].items():
        out_s = p["funnel_violations"] / rate
        lines.append(
            f"  pair {key}: distance {p['min_distance_m']:.3f}..{p['max_distance_m']:.3f} m "
            f"within ({p['R_m']:g}, {p['L']:g}); final error {p['final_distance_error_m']:.3f} m, "
            f"{p['final_angle_error_rad']:.3f} rad; e1/e2 outside funnel {out_s:.2f} s"
        )
    for vid, o in summary["obstacles"].items():
        lines.append(
            f"  vessel {vid} to obstacle {o['obstacle_id']}: min {o['min_distance_m']:.3f} m "
            f"(R_m {o['R_m']:g})"
        )
    lines.extend(f"  violation: {v}" for v in summary.get("violations", []))
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="sitl", description="usvlink fleet simulator")
    parser.add_argument("-v", "--verbose", action="store_true", help="log at debug level")
    sub = parser.add_subparsers(dest="command", required=True)
    off = sub.add_parser("offline", help="closed loop in one process, no networking")
    off.add_argument("config", help="scenario TOML file")
    off.add_argument("--out", required=True, help="run directory to write")
    off.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    off.set_defaults(func=_offline)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    return run(build_parser(), argv)
