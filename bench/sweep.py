"""How fast does a campaign run, and what does the sweep machinery cost per run?

    python bench/sweep.py                  # 40 runs of the realistic Case 2, about 1.5 minutes
    python bench/sweep.py --runs-per-value 5

In one invocation, on the same points (radio loss {0, 10, 20, 40} % x seeds):

1. bare: each run in this process, one after the other, as ``sitl offline`` computes it
   (load the scenario, the variant, the compiled closed loop, the summary), kernel warmed first;
2. ``run_campaign`` on a local pool of 1 worker, then of 2 workers: first the pool's start
   (spawn, imports, kernel warm-up: a fixed cost per campaign, timed apart), then the campaign
   from its first submission to its last row written.

Prints runs per minute of each (the campaign's time), the fixed start cost, the 2-worker
speed-up over 1 worker (target on a 2-core machine: at least 1.8x) and the per-run overhead of
the 1-worker sweep over the bare runs (target: under 10 %). Never run it while another fleet or
benchmark runs.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from concurrent.futures import Executor
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from sitl.campaign import load_campaign  # noqa: E402
from sitl.sweep import local_executor, run_campaign, run_point, warm  # noqa: E402

CAMPAIGN = """
[campaign]
name = "bench"
scenario = "{scenario}"
seeds = {seeds}

[[axis]]
key = "sim.radio.loss_probability"
values = [0.0, 0.1, 0.2, 0.4]
"""


def _pid() -> int:
    time.sleep(0.2)  # long enough that every worker gets one
    return os.getpid()


def pool_ready(pool: Executor, workers: int) -> None:
    """Return once every worker of ``pool`` has started and warmed its kernel."""
    seen: set[int] = set()
    for _ in range(20):
        seen |= {f.result() for f in [pool.submit(_pid) for _ in range(2 * workers)]}
        if len(seen) >= workers:
            return
    raise RuntimeError(f"only {len(seen)} of {workers} workers started")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--runs-per-value", type=int, default=10, help="seeds per loss value")
    p.add_argument("--config", default=str(REPO / "configs" / "realistic_case2.toml"))
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.toml"
        path.write_text(CAMPAIGN.format(scenario=args.config, seeds=args.runs_per_value))
        campaign = load_campaign(path)
        n = len(campaign.points)
        base = str(campaign.base_path)

        warm(base)
        start = time.perf_counter()
        for point in campaign.points:
            row = run_point(base, point.changes)
            assert row["status"] == "ok", row["error"]
        bare_s = time.perf_counter() - start

        walls, starts = {}, {}
        for workers in (1, 2):
            start = time.perf_counter()
            with local_executor(workers, base) as pool:
                pool_ready(pool, workers)
                starts[workers] = time.perf_counter() - start
                start = time.perf_counter()
                counts = run_campaign(campaign, Path(tmp) / f"w{workers}", pool)
                walls[workers] = time.perf_counter() - start
            assert counts["done"] == n and counts["failed"] == 0, counts

    per_min = {k: 60.0 * n / v for k, v in walls.items()}
    bare_per_min = 60.0 * n / bare_s
    speedup = walls[1] / walls[2]
    overhead = walls[1] / bare_s - 1.0
    print(f"machine: {platform.node()}, {os.cpu_count()} cores, Python {platform.python_version()}")
    print(f"{n} runs of {Path(args.config).name}, each {campaign.base.duration_s:g} s simulated")
    print(f"bare, in process:  {bare_per_min:7.1f} runs/min ({bare_s / n * 1e3:.0f} ms a run)")
    for k in (1, 2):
        print(
            f"sweep, {k} worker{'s' if k > 1 else ' '}:  {per_min[k]:7.1f} runs/min "
            f"(after {starts[k]:.1f} s of pool start)"
        )
    print(f"2 workers / 1 worker: {speedup:.2f}x (target >= 1.8x)")
    print(
        f"per-run overhead of the sweep (1 worker against bare): {overhead * 100:+.1f} % "
        "(target < 10 %)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
