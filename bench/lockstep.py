"""Lockstep speed: ``sitl fleet --lockstep --headless`` on the paper's Case 2 (200 Hz telemetry)
and on the realistic scenario (50 Hz), each against the CPU bound of its own run.

    python bench/lockstep.py [--duration 200] [--rounds 1]
    python bench/lockstep.py --against c0aafdf --scenario realistic_case2 --duration 60 --rounds 5

For each scenario it prints the wall time of the simulated run (from simulated t = 0 to its
end, as the summary's wall_clock says), the simulated/wall ratio, the CPU bound (the CPU seconds
every process of the run spent over that same span, simulator and companions, divided by the
cores), and the wall time's ratio to that bound: 1.0 would mean no core ever idled. The CPU of
the span is what the process tree had spent when simulated time ended (the summary's
wall_clock.cpu_s, read from /proc by the simulator) less what it had spent when simulated time
started (read from /proc when the simulator prints its endpoints); the companions' start-up and
shutdown are outside it, as in the wall time. It also splits that CPU between the simulator
process and its companions, from /proc read every 0.2 s (each process's last reading before
simulated time ended, less its reading at the start).

``--against REV`` runs the same on another git revision, checked out into a temporary worktree
(its own scenario files and code, the simulator and companions both), alternating with this
checkout round by round, and compares the best round of each (least disturbed by the machine's
other work): the way to tell a change in the code from a change in the machine, whose speed
varies over a day.

Targets on a 2-core machine (issue #13): at least 2.5x real time for paper_case2, at least
10x for realistic_case2, within 1.3x of the CPU bound. Run it alone on the machine.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import NamedTuple

from _cpu import Readings
from _revision import checked_out

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sitl.supervisor import tree_cpu_by_pid  # noqa: E402
from sitl.synthetic import free_port_block, with_ports  # noqa: E402

#: simulated/wall each scenario must reach (issue #13); and the wall time's to the CPU bound
TARGETS = {"paper_case2": 2.5, "realistic_case2": 10.0}
BOUND_RATIO_MAX = 1.3


class Result(NamedTuple):
    simulated_s: float
    wall_s: float
    cpu_s: float  # the whole tree over the span
    sim_cpu_s: float  # the simulator's own process over the span
    companions_cpu_s: float
    held: bool
    missed: int

    @property
    def bound_s(self) -> float:
        return self.cpu_s / (os.cpu_count() or 1)


def run(checkout: Path, name: str, duration_s: float, tmp: Path) -> Result:
    """One lockstep run of scenario ``name`` on ``checkout`` (its code and its scenario file)."""
    config = tmp / f"{name}.toml"
    text = (checkout / "configs" / f"{name}.toml").read_text()
    config.write_text(with_ports(text, free_port_block(7)))
    out = Path(tempfile.mkdtemp(prefix=f"{name}-", dir=tmp))  # a run's own: none read stale
    proc = subprocess.Popen(
        [sys.executable, "-m", "sitl", "fleet", str(config), "--headless", "--lockstep",
         "--duration", str(duration_s), "--out", str(out)],
        cwd=checkout, env={**os.environ, "PYTHONPATH": str(checkout)},
        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
    )  # fmt: skip
    assert proc.stdout is not None
    at_start: dict[int, float] | None = None
    started = 0.0
    with Readings(proc.pid) as readings:
        for line in proc.stdout:
            if at_start is None and line.startswith("vessel "):
                at_start = tree_cpu_by_pid(proc.pid)  # simulated time starts now
                started = time.monotonic()
        proc.wait()
    if proc.returncode != 0 or at_start is None:
        raise SystemExit(f"{checkout}: {name}: sitl fleet failed ({proc.returncode})")
    s = json.loads((out / "summary.json").read_text())
    wall = float(s["wall_clock"]["wall_time_s"])
    sim_cpu, companions_cpu = readings.split(at_start, started + wall)
    return Result(
        simulated_s=float(s["summary_from_s"]) + float(s["duration_s"]),
        wall_s=wall,
        cpu_s=float(s["wall_clock"]["cpu_s"]) - sum(at_start.values()),
        sim_cpu_s=sim_cpu,
        companions_cpu_s=companions_cpu,
        held=bool(s["constraints_held"]),
        missed=sum(s["lockstep"]["missed_answers"].values()),
    )


HEADER = (
    f"{'scenario':<16} {'code':>13} {'simulated':>9} {'wall':>7} {'sim/wall':>8} {'CPU':>7} "
    f"{'sim':>6} {'comp.':>6} {'bound':>7} {'wall/bound':>10} {'held':>5} {'missed':>6}"
)


def row(name: str, code: str, r: Result) -> str:
    return (
        f"{name:<16} {code:>13} {r.simulated_s:>8.1f}s {r.wall_s:>6.1f}s "
        f"{r.simulated_s / r.wall_s:>7.2f}x {r.cpu_s:>6.1f}s {r.sim_cpu_s:>5.1f}s "
        f"{r.companions_cpu_s:>5.1f}s {r.bound_s:>6.1f}s {r.wall_s / r.bound_s:>9.2f}x "
        f"{'yes' if r.held else 'NO':>5} {r.missed:>6d}"
    )


def compare(name: str, against: str, mine: list[Result], theirs: list[Result]) -> None:
    """This checkout's best round against the revision's, figure by figure."""
    figures = {
        "wall": lambda r: r.wall_s,
        "CPU": lambda r: r.cpu_s,
        "simulator CPU": lambda r: r.sim_cpu_s,
        "companions' CPU": lambda r: r.companions_cpu_s,
    }
    parts = []
    for label, of in figures.items():
        a, b = min(map(of, mine)), min(map(of, theirs))
        parts.append(f"{label} {a:.1f}/{b:.1f} s = {a / b:.2f}")
    print(f"{name}: this checkout / {against}, best rounds: " + "; ".join(parts))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--duration", type=float, default=200.0, help="simulated seconds each")
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--scenario", action="append", choices=sorted(TARGETS), help="(repeatable)")
    ap.add_argument("--against", help="a git revision to measure beside this checkout")
    args = ap.parse_args()
    names = args.scenario or list(TARGETS)
    print(f"machine: {platform.node()}, {os.cpu_count()} cores, Python {platform.python_version()}")
    print(HEADER)
    ok = True
    with tempfile.TemporaryDirectory() as tmp, checked_out_or_none(args.against) as base:
        results: dict[tuple[str, str], list[Result]] = {}
        for _ in range(args.rounds):
            for name in names:
                codes = [("this checkout", ROOT)]
                if base is not None:
                    codes.insert(0, (args.against, base))
                for code, checkout in codes:
                    r = run(checkout, name, args.duration, Path(tmp))
                    results.setdefault((name, code), []).append(r)
                    print(row(name, code, r), flush=True)
                    if checkout == ROOT:
                        ratio = r.simulated_s / r.wall_s
                        met = ratio >= TARGETS[name] and r.wall_s / r.bound_s <= BOUND_RATIO_MAX
                        ok = ok and met
    print(
        f"(CPU: the whole run's over the simulated span, split between the simulator and the "
        f"companions; targets {', '.join(f'{n} {t:g}x' for n, t in TARGETS.items())} real time, "
        f"within {BOUND_RATIO_MAX}x of the bound)"
    )
    if args.against:
        for name in names:
            compare(name, args.against, results[(name, "this checkout")],
                    results[(name, args.against)])  # fmt: skip
    print("targets met" if ok else "targets NOT met")
    return 0


def checked_out_or_none(revision: str | None) -> contextlib.AbstractContextManager[Path | None]:
    return checked_out(ROOT, revision) if revision else contextlib.nullcontext()


if __name__ == "__main__":
    raise SystemExit(main())
