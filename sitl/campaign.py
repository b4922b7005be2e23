"""A campaign file: one base scenario, the axes to sweep, seeds per point, what to keep.

    [campaign]
    name = "comms_envelope"
    scenario = "../realistic_case2.toml"   # relative to this file
    seeds = 10                             # per point: the radio seeds 1..10 (seed_key)

    [campaign.set]                         # fixed changes to the base, dotted keys
    "scenario.duration_s" = 100.0

    [[axis]]                               # a grid axis: every value with every other axis
    keys = ["controller.control_rate_hz", "sim.log_rate_hz"]   # one value, several keys
    values = [20.0, 50.0, 100.0, 200.0]

    [[axis]]
    keys = ["sim.radio.latency_s", "sim.radio.jitter_s"]
    scales = [1.0, 0.3]                    # jitter 30 % of the latency
    range = { start = 0.0, stop = 0.2, num = 5 }

    [random]                               # joint random draws, crossed with the grid
    count = 500
    seed = 22
    [[random.axis]]
    keys = ["vessel[1].sim.initial.x_m"]
    uniform = { low = -1.0, high = 1.0 }

Every key is checked against the base scenario before anything runs (a key the scenario does
not accept is an error naming it). A random draw whose scenario fails validation or the paper's
start conditions (21)-(22) is drawn again, so a campaign of ``count`` draws runs ``count``
admissible points. Pure: no runs here, only the points.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Self

import numpy as np
from pydantic import BeforeValidator, Field, field_validator, model_validator

from sitl.scenario import World, load_world
from usvlink.control.conditions import check_funnel_conditions
from usvlink.errors import ScenarioError
from usvlink.validation import Model, Strings, Weights, as_tuple, read_toml, validate

#: random draws tried per admissible point before the campaign gives up
MAX_DRAWS_PER_POINT = 50
#: the columns every result row has (the axis values come first, by axis name; ``error`` last)
CORE_COLUMNS = ("run_id", "seed", "status", "constraints_held", "worst_margin_m")
#: the figures of merit a campaign may choose (``[campaign] keep``; all by default), after the
#: pairs' margins ``margin_<i>-<j>_to_R_m`` and ``_to_L``
OTHER_COLUMNS = (
    "obstacle_margin_m",
    "final_error_m",
    "saturated_fraction",
    "breaches",
    "violations",
    "wall_time_s",
)


def figure_columns(world: World) -> list[str]:
    """The figures a campaign on ``world`` may keep."""
    pairs = [f"{v.id}-{v.leader_id}" for v in world.fleet.followers]
    return [*(f"margin_{k}_to_{b}" for k in pairs for b in ("R_m", "L")), *OTHER_COLUMNS]


class RangeSpec(Model):
    start: float
    stop: float
    num: int = Field(ge=1, le=10_000)


class UniformSpec(Model):
    low: float
    high: float

    @field_validator("high")
    @classmethod
    def _above_low(cls, high: float, info: Any) -> float:
        low = info.data.get("low")
        if low is not None and high < low:
            raise ValueError(f"must be >= low ({low})")
        return high


class NormalSpec(Model):
    mean: float
    std: float = Field(ge=0.0)


class _Keyed(Model):
    """A swept quantity: one value set on each of ``keys``, times its scale."""

    keys: Strings
    scales: Weights = ()

    @model_validator(mode="before")
    @classmethod
    def _key_alone(cls, data: Any) -> Any:
        if isinstance(data, dict) and "key" in data:
            if "keys" in data:
                raise ValueError("give key or keys, not both")
            data = {**data, "keys": [data["key"]]}
            del data["key"]
        return data

    @model_validator(mode="after")
    def _scale_per_key(self) -> Self:
        if not self.keys:
            raise ValueError("keys: needs at least one key")
        if self.scales and len(self.scales) != len(self.keys):
            raise ValueError(f"scales: one per key ({len(self.keys)})")
        return self

    def changes(self, value: Any) -> dict[str, Any]:
        if not isinstance(value, int | float) or isinstance(value, bool) or not self.scales:
            return dict.fromkeys(self.keys, value)
        return {  # a scale of 1 keeps the value's type (an integer key stays an integer)
            k: value if s == 1.0 else value * s for k, s in zip(self.keys, self.scales, strict=True)
        }

    @property
    def name(self) -> str:
        return self.keys[0]


class Axis(_Keyed):
    """A grid axis: listed values, or a range."""

    values: Annotated[tuple[Any, ...], BeforeValidator(as_tuple)] | None = None
    range: RangeSpec | None = None

    @model_validator(mode="after")
    def _one_source(self) -> Axis:
        if (self.values is None) == (self.range is None):
            raise ValueError("give values or range, exactly one")
        if self.values is not None and not self.values:
            raise ValueError("values: needs at least one value")
        return self

    def points(self) -> list[Any]:
        if self.values is not None:
            return list(self.values)
        assert self.range is not None
        return [float(v) for v in np.linspace(self.range.start, self.range.stop, self.range.num)]


class RandomAxis(_Keyed):
    """A random axis: a distribution, drawn jointly with the others of ``[random]``."""

    uniform: UniformSpec | None = None
    normal: NormalSpec | None = None

    @model_validator(mode="after")
    def _one_distribution(self) -> RandomAxis:
        if (self.uniform is None) == (self.normal is None):
            raise ValueError("give uniform or normal, exactly one")
        return self

    def draw(self, rng: np.random.Generator) -> float:
        if self.uniform is not None:
            return float(rng.uniform(self.uniform.low, self.uniform.high))
        assert self.normal is not None
        return float(rng.normal(self.normal.mean, self.normal.std))


class RandomSection(Model):
    count: int = Field(ge=1, le=1_000_000)
    seed: int = Field(0, ge=0)
    axis: Annotated[tuple[RandomAxis, ...], BeforeValidator(as_tuple)]


class CampaignSection(Model):
    name: str
    scenario: str  # the base scenario file, relative to the campaign file
    description: str = ""
    seeds: int = Field(1, ge=1, le=100_000)
    seed_key: str = "sim.radio.seed"
    first_seed: int = Field(1, ge=0)
    set: dict[str, Any] = Field(default_factory=dict)
    # figures of merit to keep beside the core columns (``figure_columns``); empty: all
    keep: Strings = ()


class CampaignFile(Model):
    campaign: CampaignSection
    axis: Annotated[tuple[Axis, ...], BeforeValidator(as_tuple)] = ()
    random: RandomSection | None = None


@dataclass(frozen=True)
class Point:
    """One run of a campaign: the changes to the base scenario (axis values, seed)."""

    run_id: str
    values: dict[str, Any]  # axis name -> value (grid and random axes)
    seed: int
    changes: dict[str, Any]  # every dotted key set, the seed's included


@dataclass(frozen=True)
class Campaign:
    """A validated campaign: its file, the base scenario and the runs it makes."""

    source: Path
    spec: CampaignFile
    base_path: Path
    base: World
    points: tuple[Point, ...]

    @property
    def name(self) -> str:
        return self.spec.campaign.name

    @property
    def columns(self) -> list[str]:
        """Its result rows' columns: the axes, the core, the figures it keeps, ``error``."""
        keep = self.spec.campaign.keep
        kept = [c for c in figure_columns(self.base) if not keep or c in keep]
        return [*self.axis_names, *CORE_COLUMNS, *kept, "error"]

    @property
    def axis_names(self) -> list[str]:
        names = [a.name for a in self.spec.axis]
        if self.spec.random is not None:
            names += [a.name for a in self.spec.random.axis]
        return names

    def world(self, point: Point) -> World:
        return self.base.variant(point.changes)

    def as_run(self) -> dict[str, Any]:
        """The campaign as run: its file, resolved, and every point."""
        return {
            "name": self.name,
            "source": str(self.source),
            "scenario": str(self.base_path),
            "campaign": self.spec.model_dump(mode="json"),
            "axes": self.axis_names,
            "points": [
                {"run_id": p.run_id, "values": p.values, "seed": p.seed, "changes": p.changes}
                for p in self.points
            ],
        }


def run_id(changes: dict[str, Any]) -> str:
    """A stable name for a run: a hash of its changes (so a resumed campaign finds it)."""
    text = json.dumps(changes, sort_keys=True, default=float)
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def load_campaign(path: str | Path) -> Campaign:
    """Read, validate and expand a campaign file. Raises ``ScenarioError`` naming the key."""
    path = Path(path)
    spec = validate(CampaignFile, read_toml(path))
    base_path = (path.parent / spec.campaign.scenario).resolve()
    if not base_path.exists():
        raise ScenarioError("campaign.scenario", f"no such file: {base_path}")
    base = load_world(base_path)
    if spec.campaign.set:
        base = _variant(base, spec.campaign.set, "campaign.set")
    # every key of every axis must be one the scenario accepts: try each axis's first value
    for k, axis in enumerate(spec.axis):
        _variant(base, axis.changes(axis.points()[0]), f"axis[{k}]")
    if spec.random is not None:
        rng = np.random.default_rng(spec.random.seed)
        for k, raxis in enumerate(spec.random.axis):
            _variant(base, raxis.changes(raxis.draw(rng)), f"random.axis[{k}]")
    _variant(base, {spec.campaign.seed_key: spec.campaign.first_seed}, "campaign.seed_key")
    known = figure_columns(base)
    for name in spec.campaign.keep:
        if name not in known:
            raise ScenarioError("campaign.keep", f"no figure {name!r}; one of {', '.join(known)}")
    return Campaign(path, spec, base_path, base, tuple(_expand(spec, base)))


def _variant(world: World, changes: dict[str, Any], where: str) -> World:
    try:
        return world.variant(changes)
    except ScenarioError as exc:
        raise ScenarioError(f"{where}: {exc.key}", exc.reason) from None


def _grid(spec: CampaignFile) -> Iterator[tuple[dict[str, Any], dict[str, Any]]]:
    """(axis values, changes) for every point of the grid axes."""
    combos: list[tuple[dict[str, Any], dict[str, Any]]] = [({}, {})]
    for axis in spec.axis:
        combos = [
            ({**vals, axis.name: v}, {**ch, **axis.changes(v)})
            for vals, ch in combos
            for v in axis.points()
        ]
    yield from combos


def _draws(spec: CampaignFile, base: World) -> list[tuple[dict[str, Any], dict[str, Any]]]:
    """The random section's admissible draws (scenario valid, start conditions met)."""
    if spec.random is None:
        return [({}, {})]
    r = spec.random
    rng = np.random.default_rng(r.seed)
    out: list[tuple[dict[str, Any], dict[str, Any]]] = []
    tries = 0
    while len(out) < r.count:
        tries += 1
        if tries > MAX_DRAWS_PER_POINT * r.count:
            raise ScenarioError(
                "random", f"only {len(out)} of {r.count} draws admissible in {tries - 1} tries"
            )
        values = {a.name: a.draw(rng) for a in r.axis}
        changes: dict[str, Any] = {}
        for a in r.axis:
            changes.update(a.changes(values[a.name]))
        if _admissible(base, changes):
            out.append((values, changes))
    return out


def _admissible(base: World, changes: dict[str, Any]) -> bool:
    try:
        w = base.variant(changes)
        check_funnel_conditions(w.fleet, w.initial_poses(), w.obstacle_table())
    except ScenarioError:
        return False
    return True


def _expand(spec: CampaignFile, base: World) -> Iterator[Point]:
    c = spec.campaign
    draws = _draws(spec, base)
    for g_values, g_changes in _grid(spec):
        for r_values, r_changes in draws:
            for seed in range(c.first_seed, c.first_seed + c.seeds):
                changes = {**c.set, **g_changes, **r_changes, c.seed_key: seed}
                yield Point(run_id(changes), {**g_values, **r_values}, seed, changes)
