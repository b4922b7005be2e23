"""The simulator's own loop: CPU per simulated second, against another revision in the same run.

    python bench/sim_cost.py --against fe9af10               # 16 vessels, 5 s, 5 rounds
    python bench/sim_cost.py --against HEAD --vessels 32 --rounds 7
    python bench/sim_cost.py --against e5c6d5e --workload radio --vessels 32

A line fleet (sitl.synthetic) with 1 kHz physics and ODOMETRY at 200 Hz on every vessel's port,
each autopilot armed in MANUAL and handed a MANUAL_CONTROL setpoint every 5 ms (as a 200 Hz
companion's, straight to ``Autopilot.handle_manual_control``, no socket read); ``FleetSim``
then advances to each setpoint's time as its wall-clock loop does. Telemetry is framed but has
nowhere to go (no peer has spoken). What is measured is the loop's own work: physics, Rover's
reads and motor ticks, the events, the telemetry's framing. The sockets are left out, so that
``bench/sitl_scale.py``'s real-time verdict, which depends on the machine's load, can be
explained by figures that do not.

The baseline is the same workload on ``--against``, checked out into a temporary git worktree
and run by this script's own copy of the workload; the two alternate round by round, each in a
process of its own, and each round's figure is the process CPU time over the simulated span. The
best round of each is compared (least disturbed by the machine's other work). The workload
uses ``FleetSim`` internals (``_advance_to``, ``Autopilot._arm``, ``_set_mode``), present from
2026-12-16 on; an older revision may not run it.

``--workload radio`` measures the simulated radio alone (``sitl.radio.Radio``, which the loop's
bus calls): every vessel of a line 4 m apart offers a state at 50 Hz, as a companion publishes
one per sample, and the arrivals are taken each step; lossless, without delay, the range 10 m
(each vessel in reach of the 4 nearest), as in ``bench/fleet_scale.py``'s chain fleets. Every
broadcast is judged on every link, so it is O(n^2) in the fleet's size; the loop workload
above does not see it (no companion publishes there).
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
from pathlib import Path

from _revision import checked_out

ROOT = Path(__file__).resolve().parents[1]

#: the workload, run with the checkout to measure first on sys.path
WORKLOAD = r"""
import os, sys, tempfile, time
from pathlib import Path
sys.path.insert(0, sys.argv[1])
from sitl.run import FleetSim
from sitl.scenario import load_world
from sitl.synthetic import free_port_block, line_fleet_toml
from usvlink.mavlink.codec import ManualControl, RoverMode

vessels, seconds = int(sys.argv[2]), float(sys.argv[3])
tmp = Path(tempfile.mkdtemp())
scenario = tmp / "line.toml"
scenario.write_text(
    line_fleet_toml(
        vessels, free_port_block(vessels), "", {"ODOMETRY": 200.0}, duration_s=3600.0,
        params={"FS_THR_ENABLE": 0, "FS_GCS_ENABLE": 0},
    )
)
with FleetSim(load_world(scenario), None, bus=False) as sim:
    for ep in sim.endpoints:
        ep.autopilot._arm(True, 0.0)
        ep.autopilot._set_mode(RoverMode.MANUAL, 0.0)
    t, steps = 0.0, round(seconds * 200)
    for warm in (True, False):
        cpu0 = time.process_time()
        for k in range(steps // 5 if warm else steps):
            t += 0.005
            for ep in sim.endpoints:
                ap = ep.autopilot
                ap.handle_manual_control(
                    ManualControl(255, 190, ap.config.sysid, 0, 0, 600 + k % 7, 0), t
                )
            sim._advance_to(t)
    moving = min(float(sim.x[ep.index][3]) for ep in sim.endpoints)
print((time.process_time() - cpu0) / seconds, moving)
"""

#: the radio alone (``--workload radio``); the same output: CPU per simulated s, and a check
RADIO_WORKLOAD = r"""
import sys, time
sys.path.insert(0, sys.argv[1])
import numpy as np
from sitl.comms import LinkModel
from sitl.radio import Radio

vessels, seconds = int(sys.argv[2]), float(sys.argv[3])
radio = Radio(10.0, LinkModel())
positions = np.column_stack([np.arange(vessels) * -4.0, np.zeros(vessels)])
t, steps, heard = 0.0, round(seconds * 50), 0
for warm in (True, False):
    cpu0 = time.process_time()
    for k in range(steps // 5 if warm else steps):
        t += 0.02
        for v in range(vessels):
            radio.offer(v, f"usv/{v}/state", b"s" * 64, t, positions)
        heard = len(radio.due(t))
print((time.process_time() - cpu0) / seconds, heard)
"""
#: workload -> (its script, the least its check may print: hulls under way, states heard)
WORKLOADS = {"loop": (WORKLOAD, 0.1), "radio": (RADIO_WORKLOAD, 1.0)}


def one_round(checkout: Path, vessels: int, seconds: float, workload: str = "loop") -> float:
    """CPU seconds per simulated second of one run of the workload on ``checkout``."""
    script, least = WORKLOADS[workload]
    out = subprocess.run(
        [sys.executable, "-c", script, str(checkout), str(vessels), str(seconds)],
        cwd=checkout,
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    if out.returncode != 0:
        raise RuntimeError(f"the workload failed on {checkout}:\n{out.stderr[-3000:]}")
    cpu, check = (float(x) for x in out.stdout.split())
    if check <= least:  # every hull under way (loop); states heard (radio)
        raise RuntimeError(f"on {checkout} the {workload} workload's check failed ({check})")
    return cpu


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--against", required=True, help="the baseline's git revision")
    parser.add_argument("--vessels", type=int, default=16)
    parser.add_argument("--seconds", type=float, default=5.0, help="simulated, per round")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--workload", choices=sorted(WORKLOADS), default="loop")
    args = parser.parse_args()
    print(
        f"machine {platform.node()}, {os.cpu_count()} cores, Python {platform.python_version()};"
        f" {args.workload} workload, {args.vessels} vessels, {args.seconds:g} simulated s a round,"
        f" {args.rounds} rounds"
    )
    with checked_out(ROOT, args.against) as base:
        runs: dict[str, list[float]] = {"this checkout": [], args.against: []}
        for _ in range(args.rounds):
            for name, tree in ((args.against, base), ("this checkout", ROOT)):
                runs[name].append(one_round(tree, args.vessels, args.seconds, args.workload))
    print("CPU s per simulated s, each round, and the best:")
    for name, cpu in runs.items():
        print(f"  {name:>14}: " + " ".join(f"{c:.3f}" for c in cpu) + f"   best {min(cpu):.3f}")
    ratio = min(runs["this checkout"]) / min(runs[args.against])
    print(f"this checkout / {args.against}: {ratio:.2f} (best against best)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
