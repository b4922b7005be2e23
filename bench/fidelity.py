"""Does the networked fleet act like the offline closed loop? The same scenario both ways.

    python bench/fidelity.py                          # the paper's Case 2, about 4 minutes
    python bench/fidelity.py --config configs/paper_case2.toml --from 30
    python bench/fidelity.py --lockstep --out runs/fidelity-lockstep
    python bench/fidelity.py --lockstep --params loop300.parm   # SCHED_LOOP_RATE 300
    python bench/fidelity.py --out runs/m --score runs/m0 runs/m1   # offline runs, scored

With ``--lockstep`` the networked run is ``sitl fleet --lockstep``: the same processes, links
and codecs, on the simulator's clock instead of the wall clock. The comparison then separates
what the networked pipeline does (nothing, if its figures equal the networked-path run's) from
what the wall clock's timing does (a paced run's difference from it).

Runs ``sitl fleet --headless`` once and ``sitl offline`` three ways, of one scenario, in one
invocation (never while another fleet runs: the networked loop's timing is what is measured).
The first offline run is the ideal loop: exact states, commands as computed, acting at their
sample. The next applies Rover's reading of the setpoints only (``[sim.offline]
quantise_commands``), at the ideal loop's timing: what the firmware's steps do, apart from any
network. The next reproduces the networked loop's command path (``--set`` keys of
``[sim.offline]``, from the networked run just made): commands in the MANUAL_CONTROL steps the
companion sends (1/1000 of full scale), states rounded to float32 as ODOMETRY carries them,
each command acting after a delay drawn from the networked run's own distribution (once per
delay seed: ``--path-seeds``, 5 by default)
(``summary.json`` ``actuation_delay_ms``), and the leader state as old as the networked
median. A third offline run replays the networked run's own timing (``sitl offline
--timing-from``: the samples its companions took, the leader states they used, the steps their
setpoints acted on), whose figures the networked run's should equal (the last columns).
Prints, per follower over the window (from ``--from`` seconds after the start to the end): the
rms of the applied surge force and yaw moment, their total variation per second (sum
of |change| over the window's length, N/s and N m/s), the fraction of samples with a command at
its limit, and the minimum distances to the leader and to the obstacles, side by side, with the
targets of the fidelity criterion (rms and total variation within 25 % of offline, or within
2 N / 2 N m where offline is below 5; saturated fraction within 2 percentage points; minimum
distances within 1 cm) against each offline run.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from sitl.autopilot.params import load_parm  # noqa: E402
from sitl.cli import with_params  # noqa: E402
from sitl.scenario import load_world  # noqa: E402
from usvlink.mavlink.codec import RoverMode  # noqa: E402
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
    offline_dir: Path,
    path_dirs: list[Path],
    networked_dir: Path,
    config: Path,
    from_s: float,
    replay_dir: Path | None = None,
    stepped_dir: Path | None = None,
) -> dict[str, Any]:
    """Per follower and quantity: the ideal loop, the networked-path runs (the first, and the
    spread over all their delay seeds), the networked run, and whether it is within target of
    the ideal loop, of the first path run, and of the path runs' spread (between its ends, or
    within target of one of them); with ``replay_dir``, also the offline replay of the
    networked run's own timing and whether the networked run equals it (to 1e-9 relative);
    with ``stepped_dir``, also the ideal loop through Rover's steps and whether the networked
    run is within target of it."""
    scenario = load_scenario(config)
    result: dict[str, Any] = {}
    for f in scenario.followers:
        off = metrics(offline_dir, f.id, from_s)
        paths = [metrics(d, f.id, from_s) for d in path_dirs]
        net = metrics(networked_dir, f.id, from_s)
        rep = metrics(replay_dir, f.id, from_s) if replay_dir is not None else None
        step = metrics(stepped_dir, f.id, from_s) if stepped_dir is not None else None
        rows = {}
        for k in off:
            values = [pm[k] for pm in paths]
            finite = [v for v in values if not np.isnan(v)]
            lo, hi = (min(finite), max(finite)) if finite else (math.nan, math.nan)
            rows[k] = {
                "offline": off[k],
                "offline_networked_path": values[0],
                "path_min": lo,
                "path_max": hi,
                "networked": net[k],
                "within": within(k, off[k], net[k]),
                "within_networked_path": within(k, values[0], net[k]),
                "within_path_spread": bool(
                    (finite and lo <= net[k] <= hi) or any(within(k, v, net[k]) for v in values)
                ),
            }
            if step is not None:
                rows[k]["offline_stepped"] = step[k]
                rows[k]["within_stepped"] = within(k, step[k], net[k])
            if rep is not None:
                rows[k]["offline_replayed"] = rep[k]
                rows[k]["equals_replay"] = bool(
                    (np.isnan(rep[k]) and np.isnan(net[k]))
                    or abs(rep[k] - net[k]) <= 1e-9 * max(1.0, abs(rep[k]))
                )
        result[str(f.id)] = rows
    return result


def score(ideal_dir: Path, run_dir: Path, config: Path, from_s: float) -> tuple[int, int, str]:
    """How many of a run's figures are within target of the ideal loop's (``compare``'s
    ``within``), of how many, and the misses (``vessel.quantity=value (ideal)``)."""
    rows = [
        (vid, key, r)
        for vid, per in compare(ideal_dir, [run_dir], run_dir, config, from_s).items()
        for key, r in per.items()
    ]
    misses = [
        f"{v}.{k}={r['networked']:.4g} ({r['offline']:.4g})" for v, k, r in rows if not r["within"]
    ]
    return len(rows) - len(misses), len(rows), " ".join(misses)


def table(result: dict[str, Any]) -> str:
    replayed = all("offline_replayed" in r for rows in result.values() for r in rows.values())
    stepped = all("offline_stepped" in r for rows in result.values() for r in rows.values())
    head = (
        "| vessel | quantity | offline, ideal | offline, networked path (seeds' spread) "
        "| networked | within target of ideal | of the path run | of the path spread |"
    )
    rule = "| --- | --- | ---: | ---: | ---: | --- | --- | --- |"
    if stepped:
        head += " offline, ideal timing, Rover's steps | within target of it |"
        rule += " ---: | --- |"
    if replayed:
        head += " offline, the run's own timing | equal |"
        rule += " ---: | --- |"
    lines = [head, rule]
    yes = {True: "yes", False: "NO"}
    for vid, rows in result.items():
        for key, r in rows.items():
            line = (
                f"| {vid} | {key} | {r['offline']:.4g} | {r['offline_networked_path']:.4g} "
                f"({r['path_min']:.4g}..{r['path_max']:.4g}) | {r['networked']:.4g} | "
                f"{yes[r['within']]} | {yes[r['within_networked_path']]} | "
                f"{yes[r['within_path_spread']]} |"
            )
            if stepped:
                line += f" {r['offline_stepped']:.4g} | {yes[r['within_stepped']]} |"
            if replayed:
                line += f" {r['offline_replayed']:.4g} | {yes[r['equals_replay']]} |"
            lines.append(line)
    total = sum(len(rows) for rows in result.values())

    def count(field: str) -> int:
        return sum(r[field] for rows in result.values() for r in rows.values())

    lines.append("")
    lines.append(
        f"within target: {count('within')} of {total} against the ideal loop, "
        f"{count('within_networked_path')} of {total} against the networked path's first run, "
        f"{count('within_path_spread')} of {total} against its spread over delay seeds"
    )
    if stepped:
        lines.append(
            f"within target of the ideal loop's timing through Rover's steps (no network): "
            f"{count('within_stepped')} of {total}"
        )
    if replayed:
        lines.append(
            f"equal to the offline replay of the run's own timing: {count('equals_replay')} "
            f"of {total}"
        )
    return "\n".join(lines)


def networked_path(networked_dir: Path, config: Path, params: str | None = None) -> list[str]:
    """``--set`` arguments for ``sitl offline`` that reproduce a networked run's command path:
    MAVLink command steps, float32 states, its actuation delays and its leader state's age
    (``params``: the ``.parm`` file the autopilots had on top of the scenario's)."""
    summary = json.loads((networked_dir / "summary.json").read_text())
    world = with_params(load_world(config), params)
    physics_hz = world.sim.physics_rate_hz
    steps, counts = [], []
    for per_vessel in summary["actuation_delay_ms"].values():
        for ms, count in per_vessel["count_by_ms"].items():
            steps.append(round(float(ms) * physics_hz / 1000.0))
            counts.append(int(count))
    # the whole tail, weight per physics step: a delay may pass a sample
    dense = np.bincount(np.array(steps, dtype=np.int64), weights=counts, minlength=1)
    dense = dense.astype(int).tolist()
    ages = [d["p50"] for d in summary["leader_age_used_ms"].values() if d]
    # the offline engine's sample grid: the control period, or the physics step when the
    # autopilots' loop ticks fall between control samples
    period_ms = 1000.0 / world.offline_grid_hz
    if "lockstep" in summary:
        # in lockstep a follower uses the leader's state of the sample before its own: with
        # uneven intervals their median is no age the offline radio can hold it to
        age_s = period_ms / 1000.0
    else:
        age_s = round(float(np.median(ages)) / period_ms) * period_ms / 1000.0 if ages else 0.0
    start_s = float(summary.get("summary_from_s") or 0.0)
    engage_ms = engage_delay_s(networked_dir, config, start_s) * 1000.0
    engage_s = round(engage_ms / period_ms) * period_ms / 1000.0
    return [
        "--set", "sim.offline.quantise_commands=true",
        "--set", "sim.offline.float32_telemetry=true",
        "--set", f"sim.offline.actuation_delay_weights={dense}",
        "--set", f"sim.offline.leader_age_s={age_s!r}",
        "--set", f"sim.offline.engage_s={engage_s!r}",
    ]  # fmt: skip


def parm_settings(path: Path) -> list[str]:
    """A ``.parm`` file as ``sitl offline --set sim.autopilot.params.NAME=VALUE`` arguments."""
    out: list[str] = []
    for name, value in load_parm(path).items():
        out += ["--set", f"sim.autopilot.params.{name}={value!r}"]
    return out


def engage_delay_s(networked_dir: Path, config: Path, start: float) -> float:
    """The median over followers of the time from the start (``start`` s of the run's time) to
    the first sample at which the autopilot is armed in MANUAL: the companion controls from
    that sample on (it asks for both at its first sample after the start)."""
    delays = []
    for f in load_scenario(config).followers:
        cols = read_timeseries(networked_dir / f"vessel-{f.id}.csv")
        manual = cols["mode"] == int(RoverMode.MANUAL)
        on = (cols["t_s"] >= start - 1e-9) & manual & (cols["armed"] == 1.0)
        if on.any():
            delays.append(float(cols["t_s"][np.argmax(on)]) - start)
    return float(np.median(delays)) if delays else 0.0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--config", default=str(REPO / "configs" / "paper_case2.toml"))
    p.add_argument("--from", dest="from_s", type=float, default=30.0)
    p.add_argument("--out", default="runs/fidelity")
    p.add_argument("--reuse", action="store_true", help="compare the runs already in --out")
    p.add_argument(
        "--lockstep", action="store_true", help="the networked run in lockstep (sitl fleet)"
    )
    p.add_argument(
        "--path-seeds", type=int, default=5, help="offline networked-path runs (delay seeds)"
    )
    p.add_argument(
        "--params",
        metavar="FILE",
        help="a .parm file for every autopilot (sitl fleet --params), e.g. SCHED_LOOP_RATE 300; "
        "the offline runs get the same as --set keys",
    )
    p.add_argument(
        "--score",
        nargs="+",
        metavar="RUN_DIR",
        help="only score these offline runs against the ideal loop (--out/offline, run first "
        "if missing), e.g. a controller change measured offline",
    )
    args = p.parse_args(argv)
    out = Path(args.out)
    if args.score:
        return score_runs(out / "offline", [Path(d) for d in args.score], args)
    offline, networked = out / "offline", out / "networked"
    replayed = out / "offline-replayed"
    stepped = out / "offline-stepped"
    paths = [out / f"offline-networked-path-{k}" for k in range(1, args.path_seeds + 1)]
    if not args.reuse:
        out.mkdir(parents=True, exist_ok=True)
        for d in (offline, stepped, networked, replayed, *paths):
            if d.exists():
                raise SystemExit(f"{d} exists: choose another --out, or --reuse it")
        py = sys.executable
        start = time.monotonic()
        subprocess.run(
            [py, "-m", "sitl", "fleet", args.config, "--headless", "--out", str(networked)]
            + (["--lockstep"] if args.lockstep else [])
            + (["--params", args.params] if args.params else []),
            check=True,
            stdout=subprocess.DEVNULL,
        )
        print(f"networked run: {time.monotonic() - start:.0f} s wall", file=sys.stderr)
        settings = networked_path(networked, Path(args.config), args.params)
        print("offline, networked path: " + " ".join(settings), file=sys.stderr)
        same = [] if args.params is None else parm_settings(Path(args.params))
        settings = [*same, *settings]
        runs = [(offline, same), (stepped, [*same, "--set", "sim.offline.quantise_commands=true"])]
        # the delay draws' seed is the radio's: a lossless, delay-free radio does not use it
        runs += [(d, [*settings, "--set", f"sim.radio.seed={k}"]) for k, d in enumerate(paths, 1)]
        for d, extra in runs:
            offline_run(args.config, d, extra)
        # the run's own timing; a run that cannot be replayed (an autopilot that navigated) says why
        if not offline_run(args.config, replayed, [*same, "--timing-from", str(networked)], False):
            print("no replay of the networked run's own timing (above)", file=sys.stderr)
    result = compare(
        offline,
        paths,
        networked,
        Path(args.config),
        args.from_s,
        replayed if (replayed / "summary.json").exists() else None,
        stepped if (stepped / "summary.json").exists() else None,
    )
    in_lockstep = "lockstep" in json.loads((networked / "summary.json").read_text())
    pace = "in lockstep" if in_lockstep else "paced by the wall clock"
    print(
        f"machine: {platform.node()}, {os.cpu_count()} cores; networked run {pace}; "
        f"window from {args.from_s:g} s after the start"
    )
    print(table(result))
    (out / "fidelity.json").write_text(json.dumps(result, indent=2) + "\n")
    return 0


def offline_run(config: str, out: Path, extra: list[str], check: bool = True) -> bool:
    """``sitl offline config`` into ``out`` with ``extra`` arguments; whether it succeeded
    (``check``: raise when it did not)."""
    proc = subprocess.run(
        [sys.executable, "-m", "sitl", "offline", config, "--out", str(out), "-q", *extra],
        check=check,
        stdout=subprocess.DEVNULL,
    )
    return proc.returncode == 0


def score_runs(ideal: Path, runs: list[Path], args: argparse.Namespace) -> int:
    if not (ideal / "summary.json").exists():
        ideal.parent.mkdir(parents=True, exist_ok=True)
        offline_run(args.config, ideal, [])
    for run in runs:
        ok, total, misses = score(ideal, run, Path(args.config), args.from_s)
        print(f"{run}: {ok} of {total} within target of the ideal loop; misses: {misses or '-'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
