"""The outer loops' gain per control sample, pure: does a tuning suit its sample rate?

Near the middle of a funnel the error transformation eps = 2 atanh(z) has slope 2, so at the
final widths the distance reference u_v answers a distance error with k1 * 4 / (rhoU + rhoL)
per metre (z1 spans rhoU + rhoL) and the heading reference r_v a heading error with
k3 * 2 / rho3 per radian. Held over one sample T, a loop of gain K removes K T of its error per
sample: the forward-Euler pole 1 - K T, which leaves the unit circle at K T = 2.

Measured on Case 2 over the realistic radio (docs/controller.md, "The outer gains and the
sample"), the claims break where the distance loop's K T crosses 2. With the paper's outer
gains k1-k3 scaled by one factor, they break at 20 Hz from 0.9 (K T = 2.25) and hold at 0.8
(2.0); at 10 Hz they break from 0.5 (2.5) and hold at 0.4 (2.0). ``sampling_warnings`` names
every follower whose tuning reaches that bound.
"""

from __future__ import annotations

from typing import NamedTuple

from usvlink.scenario import Scenario

#: K T at which a forward-Euler loop stops converging
EULER_BOUND = 2.0


class LoopGain(NamedTuple):
    """One outer loop of one follower: its gain's scenario key and its gain per sample."""

    vessel_id: int
    key: str
    loop: str  # "distance" or "heading"
    per_sample: float  # K T


def outer_gains_per_sample(scenario: Scenario) -> list[LoopGain]:
    """K T of every follower's distance and heading loops at the final funnel widths."""
    period_s = 1.0 / scenario.controller.control_rate_hz
    gains: list[LoopGain] = []
    for k, vessel in enumerate(scenario.vessels):
        f = vessel.follower
        if f is None:
            continue
        fs = f.funnels
        span_m = fs.upper.final + fs.lower.final
        gains.append(
            LoopGain(
                vessel.id,
                f"vessel[{k}].gains.k_distance",
                "distance",
                f.gains.k_distance * 4.0 / span_m * period_s,
            )
        )
        gains.append(
            LoopGain(
                vessel.id,
                f"vessel[{k}].gains.k_heading",
                "heading",
                f.gains.k_heading * 2.0 / fs.heading.final * period_s,
            )
        )
    return gains


def sampling_warnings(scenario: Scenario, vessel_id: int | None = None) -> list[tuple[str, str]]:
    """(key, reason) for every outer loop (of ``vessel_id`` alone, when given) whose gain per
    sample reaches ``EULER_BOUND``."""
    rate = scenario.controller.control_rate_hz
    return [
        (
            g.key,
            f"the {g.loop} loop corrects {g.per_sample:.2f} of its error per {rate:g} Hz "
            f"sample (at the final funnel width); from {EULER_BOUND:g} on it overshoots more "
            "than it corrects: lower the gain or widen the funnel",
        )
        for g in outer_gains_per_sample(scenario)
        if g.per_sample >= EULER_BOUND - 1e-9 and vessel_id in (None, g.vessel_id)
    ]
