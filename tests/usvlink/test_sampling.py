"""The outer loops' gain per sample (usvlink.control.sampling): the bound the measured tunings
broke at, named per follower and gain."""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path
from typing import Any

import pytest

from usvlink.control.sampling import EULER_BOUND, outer_gains_per_sample, sampling_warnings
from usvlink.scenario import parse_scenario

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def at_rate(name: str, rate_hz: float) -> Any:
    doc = copy.deepcopy(tomllib.loads((CONFIGS / name).read_text()))
    doc["controller"]["control_rate_hz"] = rate_hz
    return parse_scenario(doc)


def test_gain_per_sample_is_the_funnel_slope_times_the_gain_times_the_period() -> None:
    """Pair 1-0 of the paper: k1 = 10 over rhoU + rhoL = 0.2 m, k3 = 5 over rho3 = 0.1 rad."""
    gains = {g.key: g.per_sample for g in outer_gains_per_sample(at_rate("paper_case2.toml", 200))}
    assert gains["vessel[1].gains.k_distance"] == pytest.approx(10 * 4 / 0.2 / 200)
    assert gains["vessel[1].gains.k_heading"] == pytest.approx(5 * 2 / 0.1 / 200)
    assert gains["vessel[3].gains.k_distance"] == pytest.approx(5 * 4 / 0.2 / 200)
    # the leader has no outer loops
    assert not any(k.startswith("vessel[0].") for k in gains)


@pytest.mark.parametrize(
    ("name", "rate_hz", "warned"),
    [
        # the paper's tuning at its own rate, and at 50 Hz where it breaks (docs/controller.md)
        ("paper_case2.toml", 200.0, set()),
        (
            "paper_case2.toml",
            50.0,
            {f"vessel[{k}].gains.{g}" for k in (1, 2) for g in ("k_distance", "k_heading")}
            | {"vessel[3].gains.k_distance"},
        ),
        # ours holds at 20 Hz (K T = 1.25) and breaks at 10 Hz (2.5): the distance loops
        ("realistic_case2.toml", 20.0, set()),
        (
            "realistic_case2.toml",
            10.0,
            {"vessel[1].gains.k_distance", "vessel[2].gains.k_distance"},
        ),
    ],
)
def test_warnings_name_the_loops_at_or_past_the_euler_bound(
    name: str, rate_hz: float, warned: set[str]
) -> None:
    scenario = at_rate(name, rate_hz)
    found = sampling_warnings(scenario)
    assert {key for key, _ in found} == warned
    for key, why in found:
        per_sample = {g.key: g.per_sample for g in outer_gains_per_sample(scenario)}[key]
        assert per_sample >= EULER_BOUND - 1e-9
        assert f"{per_sample:.2f}" in why and f"{rate_hz:g} Hz" in why
    # one companion asks for its own vessel's loops only
    for k, vessel in enumerate(scenario.vessels):
        own = {key for key, _ in sampling_warnings(scenario, vessel.id)}
        assert own == {key for key in warned if key.startswith(f"vessel[{k}].")}


def test_the_simulator_commands_print_the_warnings(capsys: pytest.CaptureFixture[str]) -> None:
    from sitl.cli import warn_sampling
    from sitl.scenario import load_world

    world = load_world(CONFIGS / "realistic_case2.toml")
    warn_sampling(world)
    assert capsys.readouterr().err == ""
    warn_sampling(world.variant({"controller.control_rate_hz": 10.0, "sim.log_rate_hz": 10.0}))
    err = capsys.readouterr().err
    assert "warning: vessel[1].gains.k_distance: the distance loop corrects 2.50" in err
