"""How many vessels the whole fleet keeps in real time at 50 Hz telemetry: the simulator plus
one real ``usvlink control`` process per vessel, and the same fleet's speed in lockstep.

    python bench/fleet_scale.py [--counts 4 8 12 16] [--seconds 20] [--rounds 1]
    python bench/fleet_scale.py --counts 32 --rounds 3 --against e5c6d5e

For each size, a chain fleet (sitl.synthetic.line_fleet_toml: a leader and followers 4 m
apart, each following the vessel before it, the controller at 50 Hz) runs with ``sitl fleet
--headless`` paced by the wall clock. Real time means: no lag events (the simulator never fell
behind the wall clock), and no companion skipped more than 2 % of the ODOMETRY samples its
vessel sent (a companion that falls behind takes only the newest of a backlog: its final
diagnostics count the ones it skipped).
Then the same fleet runs with ``--lockstep`` and its simulated/wall ratio is printed.
For the paced run it also prints where the CPU went, read from /proc every 0.2 s
(``bench/_cpu.py``): the simulator's process, and a companion's on average (all its threads,
Zenoh's included), in ms of CPU per wall second, from 5 s after the last companion came up
to 1 s before the end.

With ``--rounds R`` each size runs R times in turn (a row each): near the machine's limit one
round holds and the next does not, so a size counts as held only when every round held it.
The largest size in real time is printed last. Run it alone on the machine.

The verdict is the machine's as much as the code's: on the development machine the same code's
lockstep speed at 32 vessels moved by a fifth within an hour. ``--against REV`` runs that
revision's code and fleet (checked out in a temporary git worktree, ``bench/_revision.py``)
beside this checkout's, alternating round by round, so the two meet the same machine; its rows
are labelled with the revision, and the largest size is printed for each.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from _cpu import Readings  # noqa: E402
from _revision import checked_out  # noqa: E402

from sitl.synthetic import free_port_block  # noqa: E402

RATE_HZ = 50.0
MAX_SKIPPED = 0.02
#: the CPU columns' window: from this long after the last companion appeared (its start-up,
#: imports and the kernel's load, done) to this long before the run's end
SETTLE_S = 5.0
SETTLE_END_S = 1.0
THIS = "this"

#: the chain fleet's scenario, written by the code under test's own sitl.synthetic
SCENARIO = (
    "import sys; from sitl.synthetic import line_fleet_toml as f; n, base, s = sys.argv[1:]; "
    "print(f(int(n), int(base), zenoh_port=int(base) + int(n) + 1, control_rate_hz=50.0, "
    "spacing_m=4.0, chain=True, duration_s=float(s)))"
)


def fleet(
    n: int, seconds: float, out: Path, lockstep: bool, tree: Path = ROOT
) -> tuple[dict[str, Any], tuple[float, float]]:
    """One run of an n-vessel chain fleet on the code of ``tree``: its summary, and paced the
    simulator's CPU and a companion's on average, in ms per second, once all were up
    (``_cpu.Readings.steady_ms_per_s``; NaN in lockstep, which is not read)."""
    base = free_port_block(n + 2)
    env = {**os.environ, "PYTHONPATH": str(tree)}
    config = out.with_suffix(".toml")
    config.write_text(
        subprocess.run(
            [sys.executable, "-c", SCENARIO, str(n), str(base), str(seconds)],
            cwd=tree, env=env, capture_output=True, text=True, check=True, timeout=120,
        ).stdout
    )  # fmt: skip
    args = [sys.executable, "-m", "sitl", "fleet", str(config), "--headless",
            "--duration", str(seconds), "--out", str(out)]  # fmt: skip
    if lockstep:
        args.append("--lockstep")
    err = out.with_suffix(".stderr")
    with err.open("w") as stderr:
        proc = subprocess.Popen(args, cwd=tree, env=env, stdout=subprocess.DEVNULL, stderr=stderr)
        with Readings(proc.pid) if not lockstep else contextlib.nullcontext() as readings:
            proc.wait(timeout=600)
    if proc.returncode != 0:
        raise SystemExit(f"{n} vessels: sitl fleet failed:\n{err.read_text()[-2000:]}")
    s: dict[str, Any] = json.loads((out / "summary.json").read_text())
    if readings is None:
        return s, (math.nan, math.nan)
    return s, readings.steady_ms_per_s(SETTLE_S, SETTLE_END_S)


def skipped_fraction(s: dict[str, Any], vid: str) -> float:
    """The share of its vessel's ODOMETRY samples the companion skipped."""
    sent = RATE_HZ * (float(s["summary_from_s"]) + float(s["duration_s"]))
    return float(s["controllers"][vid]["samples_skipped"]) / sent


def measure(trees: dict[str, Path], counts: list[int], seconds: float, rounds: int) -> None:
    """Each size ``rounds`` times on each tree, alternating; a row a run."""
    print(
        f"{'code':>8} {'vessels':>7} {'round':>5} {'lag events':>10} {'skipped':>8}"
        f" {'real time':>9} {'sim ms/s':>8} {'comp. ms/s':>10} {'lockstep':>9}"
    )
    largest = dict.fromkeys(trees, 0)
    with tempfile.TemporaryDirectory() as tmp:
        for n in counts:
            held = dict.fromkeys(trees, 0)
            for r in range(1, rounds + 1):
                for name, tree in trees.items():
                    out = Path(tmp) / f"{name}-{n}-{r}"
                    paced, (sim_ms, companion_ms) = fleet(
                        n, seconds, Path(f"{out}-paced"), False, tree
                    )
                    lags = int(paced["wall_clock"]["lag_events"])
                    worst = max(skipped_fraction(paced, str(k)) for k in range(n))
                    ok = lags == 0 and worst <= MAX_SKIPPED
                    held[name] += ok
                    locked, _ = fleet(n, seconds, Path(f"{out}-lock"), True, tree)
                    ratio = float(locked["wall_clock"]["sim_per_wall"])
                    print(
                        f"{name:>8} {n:>7} {r:>5} {lags:>10} {100 * worst:>7.1f}%"
                        f" {'yes' if ok else 'NO':>9} {sim_ms:>8.0f} {companion_ms:>10.1f}"
                        f" {ratio:>8.2f}x",
                        flush=True,
                    )
            for name in trees:
                if rounds > 1:
                    print(f"{name:>8} {n:>7} held real time in {held[name]} of {rounds} rounds")
                if held[name] == rounds:
                    largest[name] = max(largest[name], n)
    for name, size in largest.items():
        print(f"{name}: largest fleet in real time at {RATE_HZ:g} Hz: {size} vessels")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--counts", type=int, nargs="+", default=[4, 8, 12, 16])
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--rounds", type=int, default=1, help="runs of each size, one after another")
    ap.add_argument("--against", help="a git revision run beside this checkout, round by round")
    args = ap.parse_args()
    print(f"machine: {platform.node()}, {os.cpu_count()} cores, Python {platform.python_version()}")
    if args.against is None:
        measure({THIS: ROOT}, args.counts, args.seconds, args.rounds)
        return 0
    with checked_out(ROOT, args.against) as base:
        measure({args.against: base, THIS: ROOT}, args.counts, args.seconds, args.rounds)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
