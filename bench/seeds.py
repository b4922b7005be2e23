"""One scenario offline over a range of radio seeds: how many hold, and the spread of the claims.

    python bench/seeds.py configs/realistic_case2.toml --first 1 --last 20
    python bench/seeds.py configs/realistic_case2.toml --first 1 --last 120
    python bench/seeds.py configs/realistic_case2.toml --last 100 \
        --set controller.control_rate_hz=10 --set sim.log_rate_hz=10 --set sim.offline.engage_s=0.1

Each seed is ``sitl offline CONFIG --seed S`` (the radio's draws change; everything else is
the scenario's, with any ``--set KEY=VALUE`` as ``sitl offline`` takes them). Prints, per pair
and per follower's obstacle clearance, the range of the minimum and maximum distances over the
seeds, the worst final distance error and saturated fraction after 30 s, per follower the rms
and total variation per second of its applied surge force and yaw moment after 30 s (mean and
range over the seeds), and the seeds that broke a bound.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from sitl.cli import parse_setting, warn_sampling, with_settings  # noqa: E402
from sitl.offline import run_closed_loop  # noqa: E402
from sitl.scenario import load_world  # noqa: E402
from sitl.summary import at_law_bound, summarise  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("config")
    p.add_argument("--first", type=int, default=1)
    p.add_argument("--last", type=int, default=20)
    p.add_argument("--from", dest="from_s", type=float, default=30.0)
    p.add_argument(
        "--set", dest="settings", action="append", type=parse_setting, metavar="KEY=VALUE"
    )
    args = p.parse_args(argv)
    world = with_settings(load_world(args.config), args.settings)
    warn_sampling(world)
    spread: dict[str, list[tuple[float, float]]] = {}
    broken: list[tuple[int, list[str]]] = []
    worst_error = worst_saturation = 0.0
    worst_bound = (0.0, 0)
    actuation: dict[str, list[float]] = {}
    seeds = range(args.first, args.last + 1)
    for seed in seeds:
        w = world.variant({"sim.radio.seed": seed})
        r = run_closed_loop(w)
        s = summarise(w, "offline", r.t_s, r.truth, None)
        for key, pair in s["pairs"].items():
            spread.setdefault(f"pair {key}", []).append(
                (pair["min_distance_m"], pair["max_distance_m"])
            )
            worst_error = max(worst_error, pair["final_distance_error_m"])
        for vid, o in s["obstacles"].items():
            spread.setdefault(f"vessel {vid} to obstacle", []).append((o["min_distance_m"], 0.0))
        late = r.t_s >= args.from_s
        span = max(float(r.t_s[late][-1] - r.t_s[late][0]), 1e-9)
        for f, i in zip(w.fleet.followers, r.follower_rows, strict=True):
            worst_saturation = max(worst_saturation, float(r.saturated[late, i].mean()))
            for c, name in ((0, "tau_u (N)"), (1, "tau_r (N m)")):
                x = r.applied[late, i, c]
                actuation.setdefault(f"vessel {f.id} rms {name}", []).append(
                    float(np.sqrt(np.mean(x**2)))
                )
                actuation.setdefault(f"vessel {f.id} TV {name[:-1]}/s)", []).append(
                    float(np.abs(np.diff(x)).sum() / span)
                )
        for f, i in zip(w.fleet.followers, r.follower_rows, strict=True):
            at_bound = at_law_bound(w, f.id, r.applied[:, i, :])
            if at_bound[late].mean() > worst_bound[0]:
                worst_bound = (float(at_bound[late].mean()), seed)
        if not s["constraints_held"]:
            broken.append((seed, s["violations"]))
    n = len(seeds)
    print(f"machine: {os.cpu_count()} cores; {world.name}, seeds {args.first}..{args.last}")
    for key, value in args.settings or []:
        print(f"  --set {key}={value}")
    print(f"held {n - len(broken)} of {n}")
    for name, values in spread.items():
        lows = [v[0] for v in values]
        line = f"  {name}: min {min(lows):.3f}..{max(lows):.3f} m"
        if name.startswith("pair"):
            highs = [v[1] for v in values]
            line += f", max {min(highs):.3f}..{max(highs):.3f} m"
        print(line)
    print(f"  worst final distance error {worst_error:.3f} m")
    print(f"  worst saturated fraction after {args.from_s:g} s {worst_saturation:.3f}")
    which = f" (seed {worst_bound[1]})" if worst_bound[0] > 0.0 else ""
    label = f"worst fraction at the law's own bound after {args.from_s:g} s"
    print(f"  {label} {worst_bound[0]:.3f}{which}")
    for name, values in actuation.items():
        print(
            f"  {name} after {args.from_s:g} s: {np.mean(values):.2f} "
            f"({min(values):.2f}..{max(values):.2f})"
        )
    for seed, why in broken:
        print(f"  seed {seed}: {'; '.join(why)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
