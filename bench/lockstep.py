"""Lockstep speed: ``sitl fleet --lockstep --headless`` on the paper's Case 2 (200 Hz telemetry)
and on the realistic scenario (50 Hz), each against the CPU bound of its own run.

    python bench/lockstep.py [--duration 200] [--cores N]

For each scenario it prints the wall time of the simulated run (from simulated t = 0 to its
end, as the summary's wall_clock says), the simulated/wall ratio, the CPU bound (the CPU seconds
every process of the run spent over that same span, simulator and companions, divided by the
cores), and the wall time's ratio to that bound: 1.0 would mean no core ever idled. The CPU of
the span is what the process tree had spent when simulated time ended (the summary's
wall_clock.cpu_s, read from /proc by the simulator) less what it had spent when simulated time
started (read from /proc when the simulator prints its endpoints); the companions' start-up and
shutdown are outside it, as in the wall time.

Targets on a 2-core machine (issue #13): at least 2.5x real time for paper_case2, at least
10x for realistic_case2, within 1.3x of the CPU bound. Run it alone on the machine.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sitl.supervisor import tree_cpu_s  # noqa: E402
from sitl.synthetic import free_port_block, with_ports  # noqa: E402


def run(config: Path, duration_s: float, out: Path) -> dict[str, float]:
    start = time.monotonic()
    proc = subprocess.Popen(
        [sys.executable, "-m", "sitl", "fleet", str(config), "--headless", "--lockstep",
         "--duration", str(duration_s), "--out", str(out)],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
    )  # fmt: skip
    assert proc.stdout is not None
    at_start = None
    for line in proc.stdout:
        if at_start is None and line.startswith("vessel "):
            at_start = tree_cpu_s(proc.pid)  # simulated time starts now
    proc.wait()
    total_wall = time.monotonic() - start
    if proc.returncode != 0 or at_start is None:
        raise SystemExit(f"{config.name}: sitl fleet failed ({proc.returncode})")
    s = json.loads((out / "summary.json").read_text())
    wall = float(s["wall_clock"]["wall_time_s"])
    cpu = float(s["wall_clock"]["cpu_s"]) - at_start
    cores = os.cpu_count() or 1
    bound = cpu / cores
    return {
        "simulated_s": float(s["summary_from_s"]) + float(s["duration_s"]),
        "wall_s": wall,
        "invocation_s": total_wall,
        "cpu_s": cpu,
        "bound_s": bound,
        "held": float(bool(s["constraints_held"])),
        "missed": float(sum(s["lockstep"]["missed_answers"].values())),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--duration", type=float, default=200.0, help="simulated seconds each")
    args = ap.parse_args()
    print(f"machine: {platform.node()}, {os.cpu_count()} cores, Python {platform.python_version()}")
    print(
        f"{'scenario':<18} {'simulated':>9} {'wall':>7} {'sim/wall':>8} {'CPU':>7} "
        f"{'bound':>7} {'wall/bound':>10} {'held':>5} {'missed':>6}"
    )
    targets = {"paper_case2": 2.5, "realistic_case2": 10.0}
    ok = True
    with tempfile.TemporaryDirectory() as tmp:
        for name, target in targets.items():
            config = Path(tmp) / f"{name}.toml"
            text = (ROOT / "configs" / f"{name}.toml").read_text()
            config.write_text(with_ports(text, free_port_block(7)))
            r = run(config, args.duration, Path(tmp) / name)
            ratio = r["simulated_s"] / r["wall_s"]
            to_bound = r["wall_s"] / r["bound_s"]
            print(
                f"{name:<18} {r['simulated_s']:>8.1f}s {r['wall_s']:>6.1f}s {ratio:>7.2f}x "
                f"{r['cpu_s']:>6.1f}s {r['bound_s']:>6.1f}s {to_bound:>9.2f}x "
                f"{'yes' if r['held'] else 'NO':>5} {r['missed']:>6.0f}"
            )
            print(
                f"{'':<18} (the whole invocation, start-up included: {r['invocation_s']:.1f} s; "
                f"target {target:g}x real time, within 1.3x of the bound)"
            )
            ok = ok and ratio >= target and to_bound <= 1.3
    print("targets met" if ok else "targets NOT met")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
