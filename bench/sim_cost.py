"""The simulator's own loop: CPU per simulated second, against another revision in the same run.

    python bench/sim_cost.py --against fe9af10               # 16 vessels, 5 s, 5 rounds
    python bench/sim_cost.py --against HEAD --vessels 32 --rounds 7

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


def one_round(checkout: Path, vessels: int, seconds: float) -> float:
    """CPU seconds per simulated second of one run of the workload on ``checkout``."""
    out = subprocess.run(
        [sys.executable, "-c", WORKLOAD, str(checkout), str(vessels), str(seconds)],
        cwd=checkout,
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    if out.returncode != 0:
        raise RuntimeError(f"the workload failed on {checkout}:\n{out.stderr[-3000:]}")
    cpu, moving = (float(x) for x in out.stdout.split())
    if moving <= 0.1:  # the setpoints must have driven every hull
        raise RuntimeError(f"on {checkout} a vessel did not get under way (u = {moving} m/s)")
    return cpu


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--against", required=True, help="the baseline's git revision")
    parser.add_argument("--vessels", type=int, default=16)
    parser.add_argument("--seconds", type=float, default=5.0, help="simulated, per round")
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    print(
        f"machine {platform.node()}, {os.cpu_count()} cores, Python {platform.python_version()};"
        f" {args.vessels} vessels, {args.seconds:g} simulated s a round, {args.rounds} rounds"
    )
    with checked_out(ROOT, args.against) as base:
        runs: dict[str, list[float]] = {"this checkout": [], args.against: []}
        for _ in range(args.rounds):
            runs[args.against].append(one_round(base, args.vessels, args.seconds))
            runs["this checkout"].append(one_round(ROOT, args.vessels, args.seconds))
    print("CPU s per simulated s, each round, and the best:")
    for name, cpu in runs.items():
        print(f"  {name:>14}: " + " ".join(f"{c:.3f}" for c in cpu) + f"   best {min(cpu):.3f}")
    ratio = min(runs["this checkout"]) / min(runs[args.against])
    print(f"this checkout / {args.against}: {ratio:.2f} (best against best)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
