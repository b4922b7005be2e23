"""How many vessels the whole fleet keeps in real time at 50 Hz telemetry: the simulator plus
one real ``usvlink control`` process per vessel, and the same fleet's speed in lockstep.

    python bench/fleet_scale.py [--counts 4 8 12 16] [--seconds 20]

For each size, a chain fleet (sitl.synthetic.line_fleet_toml: a leader and followers 4 m
apart, each following the vessel before it, the controller at 50 Hz) runs with ``sitl fleet
--headless`` paced by the wall clock. Real time means: no lag events (the simulator never fell
behind the wall clock), and no companion skipped more than 2 % of the ODOMETRY samples its
vessel sent (a companion that falls behind takes only the newest of a backlog: its final
diagnostics count the ones it skipped).
Then the same fleet runs with ``--lockstep`` and its simulated/wall ratio is printed.

The largest size in real time is printed last. Run it alone on the machine.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sitl.synthetic import free_port_block, line_fleet_toml  # noqa: E402

RATE_HZ = 50.0
MAX_SKIPPED = 0.02


def fleet(n: int, seconds: float, out: Path, lockstep: bool) -> dict[str, Any]:
    base = free_port_block(n + 2)
    config = out.with_suffix(".toml")
    config.write_text(
        line_fleet_toml(
            n, base, zenoh_port=base + n + 1, control_rate_hz=RATE_HZ, spacing_m=4.0, chain=True,
            duration_s=seconds,
        )
    )  # fmt: skip
    args = [sys.executable, "-m", "sitl", "fleet", str(config), "--headless",
            "--duration", str(seconds), "--out", str(out)]  # fmt: skip
    if lockstep:
        args.append("--lockstep")
    proc = subprocess.run(args, cwd=ROOT, capture_output=True, text=True, timeout=600)
    if proc.returncode != 0:
        raise SystemExit(f"{n} vessels: sitl fleet failed:\n{proc.stderr[-2000:]}")
    s: dict[str, Any] = json.loads((out / "summary.json").read_text())
    return s


def skipped_fraction(s: dict[str, Any], vid: str) -> float:
    """The share of its vessel's ODOMETRY samples the companion skipped."""
    sent = RATE_HZ * (float(s["summary_from_s"]) + float(s["duration_s"]))
    return float(s["controllers"][vid]["samples_skipped"]) / sent


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--counts", type=int, nargs="+", default=[4, 8, 12, 16])
    ap.add_argument("--seconds", type=float, default=20.0)
    args = ap.parse_args()
    print(f"machine: {platform.node()}, {os.cpu_count()} cores, Python {platform.python_version()}")
    print(f"{'vessels':>7} {'lag events':>10} {'skipped':>8} {'real time':>9} {'lockstep':>9}")
    largest = 0
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.counts:
            paced = fleet(n, args.seconds, Path(tmp) / f"paced{n}", lockstep=False)
            lags = int(paced["wall_clock"]["lag_events"])
            worst = max(skipped_fraction(paced, str(k)) for k in range(n))
            ok = lags == 0 and worst <= MAX_SKIPPED
            locked = fleet(n, args.seconds, Path(tmp) / f"lock{n}", lockstep=True)
            ratio = float(locked["wall_clock"]["sim_per_wall"])
            print(
                f"{n:>7} {lags:>10} {100 * worst:>7.1f}% {'yes' if ok else 'NO':>9} {ratio:>8.2f}x",
                flush=True,
            )
            if ok:
                largest = max(largest, n)
    print(f"largest fleet in real time at {RATE_HZ:g} Hz: {largest} vessels")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
