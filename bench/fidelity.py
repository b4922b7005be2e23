"""Does the networked fleet act like the offline closed loop? The same scenario both ways.

    python bench/fidelity.py                          # the paper's Case 2, about 4 minutes
    python bench/fidelity.py --config configs/paper_case2.toml --from 30

Runs ``sitl fleet --headless`` once and ``sitl offline`` twice, of one scenario, in one
invocation (never while another fleet runs: the networked loop's timing is what is measured).
The first offline run is the ideal loop: exact states, commands as computed, acting at their
sample. The second reproduces the networked loop's command path (``--set`` keys of
``[sim.offline]``, from the networked run just made): commands in the MANUAL_CONTROL steps the
companion sends (1/1000 of full scale), states rounded to float32 as ODOMETRY carries them,
each command acting after a delay drawn from the networked run's own distribution
(``summary.json`` ``actuation_delay_ms``), and the leader state as old as the networked
median. Prints, per follower over the window (from ``--from`` seconds after the start to the
end): the rms of the applied surge force and yaw moment, their total variation per second (sum
of |change| over the window's length, N/s and N m/s), the fraction of samples with a command at
its limit, and the minimum distances to the leader and to the obstacles, side by side, with the
targets of the fidelity criterion (rms and total variation within 25 % of offline, or within
2 N / 2 N m where offline is below 5; saturated fraction within 2 percentage points; minimum
distances within 1 cm) against each offline run.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from sitl.scenario import load_world  # noqa: E402
from usvlink.rundir import read_timeseries  # noqa: E402
from usvlink.scenario import load_scenario  # noqa: E402

RMS_TOLERANCE = 0.25
SMALL = 5.0  # below this (N, N m) offline, an absolute tolerance applies
SMALL_TOLERANCE = 2.0
SATURATION_TOLERANCE = 0.02
DISTANCE_TOLERANCE_M = 0.01


def metrics(run_dir: Path, vessel_id: int, from_s: float) -> dict[str, float]:
    """One vessel's actuation and distances over the window, from its recorded truth."""
    summary = json.loads((run_dir / "summary.json").read_text())
    shift = float(summary.get("summary_from_s") or 0.0)
    cols = read_timeseries(run_dir / f"vessel-{vessel_id}.csv")
    t = cols["t_s"] - shift
    keep = t >= from_s - 1e-9
    t = t[keep]
    span = max(float(t[-1] - t[0]), 1e-9)
    out: dict[str, float] = {}
    for name, col in (("tau_u", "tau_u_n"), ("tau_r", "tau_r_nm")):
        x = cols[col][keep]
        out[f"rms_{name}"] = float(np.sqrt(np.mean(x**2)))
        out[f"tv_{name}"] = float(np.abs(np.diff(x)).sum() / span)
    out["saturated"] = float(np.mean(cols["saturated"][keep]))
    out["min_leader_m"] = float(np.min(cols["l_true_m"][keep]))
    ob = cols["l_ob_true_m"][keep]
    out["min_obstacle_m"] = float(np.min(ob)) if np.isfinite(ob).any() else float("nan")
    return out


def within(key: str, offline: float, networked: float) -> bool:
    if key.startswith(("rms", "tv")):
        if abs(offline) < SMALL:
            return abs(networked - offline) <= SMALL_TOLERANCE
        return abs(networked - offline) <= RMS_TOLERANCE * abs(offline)
    if key == "saturated":
        return abs(networked - offline) <= SATURATION_TOLERANCE
    if np.isnan(offline) and np.isnan(networked):
        return True
    return abs(networked - offline) <= DISTANCE_TOLERANCE_M


def compare(
    offline_dir: Path, path_dir: Path, networked_dir: Path, config: Path, from_s: float
) -> dict[str, Any]:
    scenario = load_scenario(config)
    result: dict[str, Any] = {}
    for f in scenario.followers:
        off = metrics(offline_dir, f.id, from_s)
        pth = metrics(path_dir, f.id, from_s)
        net = metrics(networked_dir, f.id, from_s)
        result[str(f.id)] = {
            k: {
                "offline": off[k],
                "offline_networked_path": pth[k],
                "networked": net[k],
                "within": within(k, off[k], net[k]),
                "within_networked_path": within(k, pth[k], net[k]),
            }
            for k in off
        }
    return result


def table(result: dict[str, Any]) -> str:
    lines = [
        "| vessel | quantity | offline, ideal | offline, networked path | networked "
        "| within target of ideal | of networked path |",
        "| --- | --- | ---: | ---: | ---: | --- | --- |",
    ]
    for vid, rows in result.items():
        for key, r in rows.items():
            lines.append(
                f"| {vid} | {key} | {r['offline']:.4g} | {r['offline_networked_path']:.4g} | "
                f"{r['networked']:.4g} | {'yes' if r['within'] else 'NO'} | "
                f"{'yes' if r['within_networked_path'] else 'NO'} |"
            )
    within_path = sum(r["within_networked_path"] for rows in result.values() for r in rows.values())
    within_ideal = sum(r["within"] for rows in result.values() for r in rows.values())
    total = sum(len(rows) for rows in result.values())
    lines.append("")
    lines.append(
        f"within target: {within_ideal} of {total} against the ideal loop, "
        f"{within_path} of {total} against the networked path"
    )
    return "\n".join(lines)


def networked_path(networked_dir: Path, config: Path) -> list[str]:
    """``--set`` arguments for ``sitl offline`` that reproduce a networked run's command path:
    MAVLink command steps, float32 states, its actuation delays and its leader state's age."""
    summary = json.loads((networked_dir / "summary.json").read_text())
    world = load_world(config)
    physics_hz = world.sim.physics_rate_hz
    weights: dict[int, int] = {}
    for per_vessel in summary["actuation_delay_ms"].values():
        for ms, count in per_vessel["count_by_ms"].items():
            step = round(float(ms) * physics_hz / 1000.0)
            weights[step] = weights.get(step, 0) + int(count)
    substeps = round(physics_hz / world.control_rate_hz)
    dense = [0] * substeps  # delays reaching the next sample act on the sample's last step
    for step, count in weights.items():
        dense[min(step, substeps - 1)] += count
    ages = [d["p50"] for d in summary["leader_age_used_ms"].values() if d]
    period_ms = 1000.0 / world.control_rate_hz
    age_s = round(float(np.median(ages)) / period_ms) * period_ms / 1000.0 if ages else 0.0
    return [
        "--set", "sim.offline.quantise_commands=true",
        "--set", "sim.offline.float32_telemetry=true",
        "--set", f"sim.offline.actuation_delay_weights={dense}",
        "--set", f"sim.offline.leader_age_s={age_s!r}",
    ]  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--config", default=str(REPO / "configs" / "paper_case2.toml"))
    p.add_argument("--from", dest="from_s", type=float, default=30.0)
    p.add_argument("--out", default="runs/fidelity")
    p.add_argument("--reuse", action="store_true", help="compare the runs already in --out")
    args = p.parse_args(argv)
    out = Path(args.out)
    offline, path, networked = out / "offline", out / "offline-networked-path", out / "networked"
    if not args.reuse:
        out.mkdir(parents=True, exist_ok=True)
        for d in (offline, path, networked):
            if d.exists():
                raise SystemExit(f"{d} exists: choose another --out, or --reuse it")
        py = sys.executable
        start = time.monotonic()
        subprocess.run(
            [py, "-m", "sitl", "fleet", args.config, "--headless", "--out", str(networked)],
            check=True,
            stdout=subprocess.DEVNULL,
        )
        print(f"networked run: {time.monotonic() - start:.0f} s wall", file=sys.stderr)
        settings = networked_path(networked, Path(args.config))
        print("offline, networked path: " + " ".join(settings), file=sys.stderr)
        for d, extra in ((offline, []), (path, settings)):
            subprocess.run(
                [py, "-m", "sitl", "offline", args.config, "--out", str(d), "-q", *extra],
                check=True,
                stdout=subprocess.DEVNULL,
            )
    result = compare(offline, path, networked, Path(args.config), args.from_s)
    print(f"machine: {os.cpu_count()} cores; window from {args.from_s:g} s after the start")
    print(table(result))
    (out / "fidelity.json").write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
