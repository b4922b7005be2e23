"""How much actuation delay does a tuning take, with and without ``[companion] predict_own``?

    python bench/delay.py                                   # both shipped files, ~3 minutes
    python bench/delay.py configs/paper_case2.toml --delays-ms 0 2 3 4 8
    python bench/delay.py --seeds 1 2 3
    python bench/delay.py --rc-input scheduled              # both read as Rover reads them

Each cell is ``sitl offline CONFIG`` with every command acting a fixed number of milliseconds
after its sample (``[sim.offline] actuation_delay_weights`` of one delay, the previous command
held until then; 1 kHz physics), once with the companion's commands computed on the sampled
state as the paper's law has them, and once brought to the instant they act
(``predict_own``: offline, over the delay the engine draws, which a networked companion can only
estimate). Prints per cell: whether every bound held over all seeds, the closest any pair came
to its bounds (the worst margin: to R_m, to L and to the obstacles' l_1b, m), the largest share
of samples after ``--from`` seconds at the law's own bound (``law_bound``: the funnel law's eps
saturation, where a sampled-data limit cycle rides) and the largest rms yaw moment after
``--from`` (N m). ``--rc-input`` overrides each file's ``[sim.autopilot] rc_input``: with
"scheduled" each command acts from the autopilot's first read of its RC input after the delay
(``Rover::read_radio``, 50 Hz), the samples falling on reads (the worst phase: a command
handled on a read waits for the next), and ``predict_own`` still brings the state over the
delay only (what a companion can estimate). Offline runs do not depend on the machine's load.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from sitl.autopilot.rcin import RC_INPUTS  # noqa: E402
from sitl.offline import run_closed_loop  # noqa: E402
from sitl.scenario import World, load_world  # noqa: E402
from sitl.summary import at_law_bound, summarise  # noqa: E402
from sitl.sweep import figures  # noqa: E402

CONFIGS = ("configs/paper_case2.toml", "configs/realistic_case2.toml")
DELAYS_MS = (0, 2, 3, 4, 5, 8, 12, 20, 25, 30, 40, 60)


def cell(
    world: World, delay_ms: int, predict: bool, seeds: list[int], from_s: float, rc_input: str
) -> str:
    held = True
    margin = np.inf
    at_bound = rms_r = 0.0
    for seed in seeds:
        w = world.variant(
            {
                "sim.radio.seed": seed,
                "sim.offline.actuation_delay_s": 0.0,
                "sim.offline.actuation_delay_weights": [0.0] * delay_ms + [1.0],
                "companion.predict_own": predict,
                "sim.autopilot.rc_input": rc_input,
                "sim.offline.rc_read_offset_s": 0.0,  # samples on reads: the worst phase
            }
        )
        r = run_closed_loop(w)
        s = summarise(w, "offline", r.t_s, r.truth, None)
        held = held and bool(s["constraints_held"])
        margin = min(margin, figures(s)["worst_margin_m"])
        late = r.t_s >= from_s
        for f, i in zip(w.fleet.followers, r.follower_rows, strict=True):
            at_bound = max(at_bound, float(at_law_bound(w, f.id, r.applied[:, i, :])[late].mean()))
            rms_r = max(rms_r, float(np.sqrt(np.mean(r.applied[late, i, 1] ** 2))))
    verdict = "held" if held else "BROKEN"
    return f"{verdict:6s} {margin:+7.3f} {at_bound:6.3f} {rms_r:6.1f}"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("configs", nargs="*", default=list(CONFIGS))
    p.add_argument("--delays-ms", type=int, nargs="+", default=list(DELAYS_MS))
    p.add_argument("--seeds", type=int, nargs="+", default=[1])
    p.add_argument("--from", dest="from_s", type=float, default=30.0)
    p.add_argument("--rc-input", choices=RC_INPUTS, default=None, help="default: each file's")
    args = p.parse_args(argv)
    print(
        f"machine: {platform.node()}, {os.cpu_count()} cores, Python {platform.python_version()};"
        f" seeds {args.seeds}, figures after {args.from_s:g} s"
    )
    for config in args.configs:
        world = load_world(Path(config))
        rc_input = args.rc_input or world.autopilot.rc_input
        print(f"\n{world.name}, control at {world.control_rate_hz:g} Hz, rc_input {rc_input}")
        head = "verdict margin  bound  rms_r"
        print(f"{'delay':>8s} | {'as sampled: ' + head:40s} | predict_own: {head}")
        for d in args.delays_ms:
            plain = cell(world, d, False, args.seeds, args.from_s, rc_input)
            ahead = cell(world, d, True, args.seeds, args.from_s, rc_input)
            print(f"{d:5d} ms | {'':12s}{plain:28s} | {'':13s}{ahead}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
