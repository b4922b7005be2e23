"""Which conditions keep the paper's Case 2 claims, for the paper's tuning and for ours.

    python bench/conditions.py                 # 4 tunings x 64 conditions x 3 seeds, offline
    python bench/conditions.py --seeds 1 --jobs 2

Every cell is ``sitl offline`` of the Case 2 geometry at a control (= telemetry) rate, with the
leader's state over the radio at 10 Hz with a latency (jitter 30 % of it) and a loss
probability (in bursts of mean 3), one telemetry sample of pipeline, and the networked command
path as ``configs/realistic_case2.toml`` models it: commands in MANUAL_CONTROL steps, float32
states, actuation delays drawn from those the networked fleet showed, and each command acting
from the autopilot's next read of its RC input after that (``Rover::read_radio``, 50 Hz; the
paper's files read on arrival, and ``--rc-input on_arrival`` reads every tuning so), the
samples falling on reads: the worst phase, where a command handled on a read waits a whole
read period. A cell says how
many seeds held (distances inside (R_m, L) and obstacle clearances above R_m over the whole
run, from truth) and the worst margin over them: the smallest of l - R_m, L - l and
l_ob - R_m, in metres, negative when a bound was crossed.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from itertools import product
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from sitl.scenario import load_world  # noqa: E402
from sitl.sweep import figures  # noqa: E402

RATES_HZ = (20.0, 50.0, 100.0, 200.0)
LATENCIES_S = (0.0, 0.05, 0.1, 0.2)
LOSSES = (0.0, 0.1, 0.2, 0.4)
#: the paper's law as published: no sampled-data authority limit
UNCAPPED = {f"vessel[*].{key}": None for key in ("surge_inertia_kg", "yaw_inertia_kgm2")}
#: name -> (scenario, changes): the paper's law as published with the companion's defaults; the
#: paper's tuning with the sampled-data authority limit (configs/paper_case2.toml as shipped);
#: the same with our age limits (which change holds what); and ours
TUNINGS: dict[str, tuple[str, dict[str, Any]]] = {
    "paper, uncapped": ("configs/paper_case2.toml", UNCAPPED),
    "paper": ("configs/paper_case2.toml", {}),
    "paper funnels, our age limits": (
        "configs/paper_case2.toml",
        {"companion.leader_max_age_s": 3.0, "companion.hold_last_s": 0.5},
    ),
    "ours": ("configs/realistic_case2.toml", {}),
}


@functools.cache
def networked_delay_weights() -> tuple[float, ...]:
    """The actuation delays the networked realistic fleet measured (its scenario keeps them)."""
    return load_world(REPO / "configs" / "realistic_case2.toml").sim.offline.actuation_delay_weights


def conditions(
    rate_hz: float, latency_s: float, loss: float, seed: int, rc_input: str = "scheduled"
) -> dict[str, Any]:
    return {
        "controller.control_rate_hz": rate_hz,
        "sim.log_rate_hz": rate_hz,
        "sim.radio.state_rate_hz": 10.0,
        "sim.radio.latency_s": latency_s,
        "sim.radio.jitter_s": 0.3 * latency_s,
        "sim.radio.loss_probability": loss,
        "sim.radio.mean_burst": 3.0,
        "sim.radio.seed": seed,
        "sim.offline.leader_age_s": 1.0 / rate_hz,
        # the networked command path, as configs/realistic_case2.toml measured it
        "sim.offline.actuation_delay_s": 0.0,
        "sim.offline.actuation_delay_weights": networked_delay_weights(),
        "sim.offline.quantise_commands": True,
        "sim.offline.float32_telemetry": True,
        "sim.autopilot.rc_input": rc_input,
        "sim.offline.rc_read_offset_s": 0.0,  # samples on reads: the worst phase
    }


def one(args: tuple[str, float, float, float, int, str]) -> dict[str, Any]:
    from sitl.offline import run_closed_loop
    from sitl.scenario import load_world
    from sitl.summary import summarise

    name, rate, latency, loss, seed, rc_input = args
    config, changes = TUNINGS[name]
    cond = conditions(rate, latency, loss, seed, rc_input)
    world = load_world(REPO / config).variant({**changes, **cond})
    record = run_closed_loop(world)
    summary = summarise(world, "offline", record.t_s, record.truth, None)
    return {
        "config": name,
        "rate_hz": rate,
        "latency_s": latency,
        "loss": loss,
        "seed": seed,
        "held": bool(summary["constraints_held"]),
        "margin_m": figures(summary)["worst_margin_m"],
    }


def table(rows: list[dict[str, Any]], config: str) -> str:
    head = "| rate Hz | latency ms | " + " | ".join(f"loss {round(x * 100)} %" for x in LOSSES)
    lines = [head + " |", "| ---: | ---: |" + " --- |" * len(LOSSES)]
    for rate, lat in product(RATES_HZ, LATENCIES_S):
        cells = []
        for loss in LOSSES:
            cell = [
                r
                for r in rows
                if r["config"] == config
                and r["rate_hz"] == rate
                and r["latency_s"] == lat
                and r["loss"] == loss
            ]
            held = sum(r["held"] for r in cell)
            worst = min(r["margin_m"] for r in cell)
            word = "held" if held == len(cell) else "BROKEN"
            cells.append(f"{word} {held}/{len(cell)}, {worst:+.2f}")
        lines.append(f"| {rate:g} | {lat * 1e3:g} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    p.add_argument("--out", default="runs/conditions.json")
    p.add_argument("--rc-input", choices=("scheduled", "on_arrival"), default="scheduled")
    args = p.parse_args(argv)
    jobs = [
        (name, rate, lat, loss, seed, args.rc_input)
        for name in TUNINGS
        for rate, lat, loss in product(RATES_HZ, LATENCIES_S, LOSSES)
        for seed in range(1, args.seeds + 1)
    ]
    with ProcessPoolExecutor(args.jobs) as pool:
        rows = list(pool.map(one, jobs, chunksize=4))
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(rows, indent=1) + "\n")
    print(
        f"machine: {os.cpu_count()} cores; {len(rows)} offline runs, rc_input {args.rc_input}; "
        "cell: seeds held, worst margin m"
    )
    for name, (config, changes) in TUNINGS.items():
        print(f"\n{name} ({config} {json.dumps(changes) if changes else ''}):\n")
        print(table(rows, name))
    return 0


if __name__ == "__main__":
    sys.exit(main())
