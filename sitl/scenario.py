"""What only the simulator knows: the scenario file's ``sim`` tables.

``[sim]`` (physics and log rates), ``[sim.router]`` (the embedded Zenoh router),
``[sim.autopilot]`` (the simulated autopilots' failsafe, allowed sources and telemetry
schedules), ``[sim.radio]``, ``[sim.sensors]``, ``[[sim.leader_path]]`` (the global leader's
scripted path), ``[[sim.obstacle]]`` (the world's obstacles) and each vessel's ``sim`` table
(hull preset, initial state, disturbance). The companion-side sections are read by
``usvlink.scenario``; a ``World`` holds both, aligned by vessel index.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping
from enum import StrEnum
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import numpy.typing as npt
from pydantic import ConfigDict, Field, field_validator, model_validator

from sitl.autopilot.params import check_assignments
from sitl.autopilot.streams import (
    DEFAULT_GCS_RATES_HZ,
    DEFAULT_RATES_HZ,
    TELEMETRY_MESSAGES,
    autopilot_loop,
    loop_pattern,
)
from sitl.comms import LinkModel
from sitl.dynamics.hull import HULL_PRESETS, HullParams, control_point_offset_m
from usvlink.control.formation import VesselPose
from usvlink.errors import ScenarioError
from usvlink.scenario import SIMULATOR_KEY, Scenario, parse_scenario
from usvlink.validation import (
    Model,
    NonNegative,
    Positive,
    Strings,
    Triple,
    Weights,
    angle_from_degrees,
    read_toml,
    validate,
)

MAX_RATE_HZ = 2000.0

#: The simulated fleet's parameter file over ArduPilot's defaults: what docs/real-rover.md sets
#: on a real Rover boat driven by its companion. Ground stations from 245 (MAVSDK) to 255
#: (MAVProxy, QGroundControl, the companion) are GCS ids and nobody else is heard; no RC receiver
#: is fitted: the companion's setpoints are the RC input, and the radio failsafe stops the thrust
#: 1 s after they stop (``RC_FS_TIMEOUT``); the GCS failsafe (heartbeats and setpoints) is on;
#: an override lives 1 s; no dead zone, so small setpoints are not lost; the main loop at 400 Hz,
#: so that telemetry can stream at 200 Hz; the throttle not slewed. A leader on waypoints
#: sails at the paper's 0.2 m/s and turns at most 6 deg/s (the paper's leader: 0.1 rad/s).
FLEET_PARAMETERS: dict[str, float] = {
    "MAV_GCS_SYSID": 245,
    "MAV_GCS_SYSID_HI": 255,
    "MAV_OPTIONS": 1,
    "FS_THR_ENABLE": 1,
    "FS_GCS_ENABLE": 1,
    "FS_GCS_TIMEOUT": 2,
    "RC_OVERRIDE_TIME": 1.0,
    "RC1_DZ": 0,
    "RC3_DZ": 0,
    "WP_SPEED": 0.2,
    "WP_RADIUS": 1.0,
    "ATC_STR_RAT_MAX": 6.0,
    # ArduPilot sends no message faster than 0.8 x the loop rate (Rover's default 50 Hz gives
    # ODOMETRY at 40 Hz at most); 400 lets the paper's 200 Hz through
    "SCHED_LOOP_RATE": 400,
    # the companion's surge force as it computed it: no throttle slew. The vessels steer with a
    # servo (the firmware's SERVO1_FUNCTION 26, SERVO3_FUNCTION 70), whose MANUAL applies the
    # steering as sent with the default PILOT_STEER_TYPE 0 (docs/real-rover.md)
    "MOT_SLEWRATE": 0,
}
DEFAULT_ZETA_TOLERANCE_M = 1e-6


def _merge_rates(value: Any, defaults: dict[str, float]) -> Any:
    """A ``rates_hz`` table over its defaults; names and ranges checked."""
    if not isinstance(value, dict):
        return value
    for name, rate in value.items():
        if name not in TELEMETRY_MESSAGES:
            raise ValueError(
                f"unknown telemetry message {name!r}; known: {', '.join(TELEMETRY_MESSAGES)}"
            )
        if isinstance(rate, bool) or not isinstance(rate, int | float):
            raise ValueError(f"{name}: expected a number, got {rate!r}")
        if not 0.0 <= rate <= MAX_RATE_HZ:
            raise ValueError(f"{name}: must lie in [0, {MAX_RATE_HZ:g}] Hz, got {rate!r}")
    return {**defaults, **{k: float(v) for k, v in value.items()}}


class AutopilotSection(Model):
    """``[sim.autopilot]``: the simulated autopilots."""

    #: every vessel's parameter file (ArduPilot names, ``sitl.autopilot.params``), over the
    #: firmware defaults: ``FLEET_PARAMETERS`` unless the scenario gives its own values
    params: dict[str, float] = Field(default_factory=lambda: dict(FLEET_PARAMETERS))
    rates_hz: dict[str, float] = Field(default_factory=lambda: dict(DEFAULT_RATES_HZ))
    gcs_rates_hz: dict[str, float] = Field(default_factory=lambda: dict(DEFAULT_GCS_RATES_HZ))
    #: when a setpoint's RC override is read (``sitl.autopilot.rcin``): "scheduled", by
    #: ``Rover::read_radio`` at 50 Hz, as every Rover does; "on_arrival", as it is handled
    #: (an ideal autopilot: the paper's loop)
    rc_input: Literal["scheduled", "on_arrival"] = "scheduled"

    @field_validator("params", mode="before")
    @classmethod
    def _params(cls, value: Any) -> Any:
        if not isinstance(value, dict):
            return value
        try:
            checked = check_assignments(value)
        except ScenarioError as exc:
            raise ValueError(str(exc)) from None
        return {**FLEET_PARAMETERS, **checked}

    @field_validator("rates_hz", mode="before")
    @classmethod
    def _own_rates(cls, value: Any) -> Any:
        return _merge_rates(value, DEFAULT_RATES_HZ)

    @field_validator("gcs_rates_hz", mode="before")
    @classmethod
    def _gcs_rates(cls, value: Any) -> Any:
        return _merge_rates(value, DEFAULT_GCS_RATES_HZ)


class RadioSection(Model):
    """``[sim.radio]``: which vessel hears which over the simulated radio."""

    range_m: Positive | None = None  # None: the smallest comm_range_m of the followers
    loss_probability: float = Field(0.0, ge=0.0, le=1.0)
    #: broadcasts lost in a row on average (Gilbert-Elliott, sitl.comms); None: independent
    mean_burst: float | None = Field(None, ge=1.0)
    latency_s: float = Field(0.0, ge=0.0, le=10.0)
    jitter_s: float = Field(0.0, ge=0.0, le=10.0)  # standard deviation of the latency
    state_rate_hz: Positive | None = None  # a sender's broadcast rate; None: every state
    seed: int = Field(1, ge=0)

    def link_model(self) -> LinkModel:
        return LinkModel(
            self.latency_s,
            self.jitter_s,
            self.loss_probability,
            self.mean_burst,
            self.state_rate_hz,
            self.seed,
        )


class SensorSection(Model):
    """``[sim.sensors]``: each vessel's obstacle detections."""

    obstacle_range_m: Positive = 30.0
    obstacle_rate_hz: Positive = 20.0


class Segment(Model):
    """One piece of the leader's path: u, v, r from ``t_start_s`` (r may oscillate)."""

    t_start_s: NonNegative
    surge_mps: float
    sway_mps: float = 0.0
    yaw_rate_radps: float = 0.0
    yaw_rate_amplitude_radps: float = 0.0
    yaw_rate_period_s: NonNegative = Field(0.0, validate_default=True)

    @field_validator("yaw_rate_period_s")
    @classmethod
    def _period(cls, period: float, info: Any) -> float:
        if info.data.get("yaw_rate_amplitude_radps", 0.0) != 0.0 and period <= 0.0:
            raise ValueError("must be > 0 when an amplitude is given")
        return period

    @property
    def yaw_rate_omega_radps(self) -> float:
        p = self.yaw_rate_period_s
        return 2.0 * math.pi / p if p > 0.0 else 0.0


class Waypoint(Model):
    """A waypoint of the leader's route, in the fleet frame (NED from the datum)."""

    north_m: float = Field(alias="x_m")
    east_m: float = Field(alias="y_m")


class Obstacle(Model):
    """A circular obstacle in the fleet frame (radius 0: a point, as in the paper)."""

    id: int = Field(ge=0)
    north_m: float = Field(alias="x_m")
    east_m: float = Field(alias="y_m")
    radius_m: NonNegative = 0.0


class InitialState(Model):
    """Pose and body velocities at t = 0."""

    x_m: float
    y_m: float
    psi_rad: float = 0.0
    u_mps: float = 0.0
    v_mps: float = 0.0
    r_radps: float = 0.0

    @model_validator(mode="before")
    @classmethod
    def _degrees(cls, data: Any) -> Any:
        return angle_from_degrees(data, "psi")

    @property
    def pose(self) -> VesselPose:
        return VesselPose(self.x_m, self.y_m, self.psi_rad, self.u_mps, self.v_mps, self.r_radps)


class Disturbance(Model):
    """Per-DOF (surge, sway, yaw) accelerations; all zero means none."""

    constant: Triple = (0.0, 0.0, 0.0)
    amplitude: Triple = (0.0, 0.0, 0.0)
    period_s: Triple = Field((0.0, 0.0, 0.0), validate_default=True)
    phase_rad: Triple = (0.0, 0.0, 0.0)
    walk_sigma: Triple = (0.0, 0.0, 0.0)
    walk_bound: Triple = Field((0.0, 0.0, 0.0), validate_default=True)
    seed: int = Field(0, ge=0)

    @field_validator("period_s")
    @classmethod
    def _periods(cls, period: tuple[float, ...], info: Any) -> tuple[float, ...]:
        amp = info.data.get("amplitude", (0.0,) * 3)
        if any(a != 0.0 and p <= 0.0 for a, p in zip(amp, period, strict=True)):
            raise ValueError("must be > 0 where amplitude is non-zero")
        return period

    @field_validator("walk_bound")
    @classmethod
    def _walk(cls, bound: tuple[float, ...], info: Any) -> tuple[float, ...]:
        sigma = info.data.get("walk_sigma", (0.0,) * 3)
        if any(s < 0.0 for s in sigma) or any(b < 0.0 for b in bound):
            raise ValueError("walk_sigma and walk_bound must be >= 0")
        if any(s > 0.0 and b <= 0.0 for s, b in zip(sigma, bound, strict=True)):
            raise ValueError("must be > 0 where walk_sigma is non-zero")
        return bound


class VesselSim(Model):
    """``[vessel.sim]``: what the simulator knows of one vessel."""

    hull: Literal["cybership2_2005", "cybership2_2004"] = "cybership2_2005"
    initial: InitialState
    disturbance: Disturbance = Disturbance()
    #: how long before the run's start the vessel's autopilot booted: its telemetry clock
    #: (ODOMETRY's time_usec, SYSTEM_TIME's time_boot_ms) reads that much more than the
    #: simulator's time, as two real autopilots' clocks differ. Whole milliseconds; paced runs
    #: only (lockstep and the replay take the telemetry clock for the simulator's)
    booted_before_s: NonNegative = 0.0

    @field_validator("booted_before_s")
    @classmethod
    def _whole_ms(cls, value: float) -> float:
        if abs(value * 1000.0 - round(value * 1000.0)) > 1e-6:
            raise ValueError("must be a whole number of milliseconds")
        return value

    @property
    def booted_us(self) -> int:
        return round(self.booted_before_s * 1000.0) * 1000

    @property
    def hull_params(self) -> HullParams:
        return HULL_PRESETS[self.hull]


class RouterSection(Model):
    """``[sim.router]``: the Zenoh router the simulator hosts (``listen = []`` for none)."""

    listen: Strings = ("tcp/127.0.0.1:7447",)


class OfflineTiming(Model):
    """``[sim.offline]``: a networked loop's timing for ``sitl offline`` to reproduce."""

    leader_age_s: NonNegative = 0.0  # a whole number of offline samples (World.offline_grid_hz)
    actuation_delay_s: NonNegative = 0.0  # a whole number of physics steps, below one sample
    # Drawn delays on top, per follower and sample: the weight of 0, 1, 2, ... more physics
    # steps (a networked summary's actuation_delay_ms count_by_ms, at 1 kHz physics); a delay
    # may reach past the next sample, and the commands still act in their samples' order
    actuation_delay_weights: Weights = ()
    # as the companion sends them (MANUAL_CONTROL axes) and Rover reads them (RC channels:
    # whole-percent throttle, centidegree steering, RCn_DZ)
    quantise_commands: bool = False
    # what ODOMETRY carries: float32 states, the yaw from its float32 quaternion, and time in
    # whole microseconds on the autopilot's clock (which reads [companion] start_s at the start)
    float32_telemetry: bool = False
    # the followers' first controlled sample after the start: the networked companion arms and
    # sets MANUAL at its first sample and controls from the one after (zero commands until then)
    engage_s: NonNegative = 0.0  # a whole number of control samples
    # the autopilots' reads of their RC input (``Rover::read_radio``, with ``[sim.autopilot]
    # rc_input`` scheduled) this long after the grid of their main loop from boot, on which
    # the offline ODOMETRY samples lie, as in lockstep, where each stream starts at boot; a
    # paced fleet's companions ask for theirs later, and its samples come that much off it
    rc_read_offset_s: Annotated[float, Field(ge=0.0, lt=1.0)] = 0.0

    @field_validator("actuation_delay_weights")
    @classmethod
    def _some_weight(cls, weights: tuple[float, ...]) -> tuple[float, ...]:
        if weights and sum(weights) <= 0.0:
            raise ValueError("needs a positive weight")
        return weights


class Security(StrEnum):
    """How a simulated run protects its links (``[sim] security``)."""

    OPEN = "open"
    SIGNED = "signed"  # MAVLink 2 signing, keys made for the run
    SECURE = "secure"  # signing and the authenticated bus with its access control


class SimSection(Model):
    """``[sim]``."""

    physics_rate_hz: Positive
    log_rate_hz: Positive | None = None  # default: the control rate
    restart_companions: bool = False  # sitl fleet restarts a companion that exits
    #: "open"; "signed": MAVLink 2 signing with keys made for the run; "secure": signing and
    #: the authenticated bus (the same as ``--sign`` and ``--secure``)
    security: Annotated[Security, Field(strict=False)] = Security.OPEN
    offline: OfflineTiming = OfflineTiming()
    router: RouterSection = RouterSection()
    setup: Annotated[AutopilotSection, Field(alias="autopilot")] = AutopilotSection()
    radio: RadioSection = RadioSection()
    sensors: SensorSection = SensorSection()
    leader_path: tuple[Segment, ...] = ()
    #: the leader's mission instead of the scripted path: sailed in AUTO (``sitl.guidance``),
    #: loaded in its autopilot as if uploaded; a route uploaded in a run replaces it
    leader_waypoints: tuple[Waypoint, ...] = ()
    obstacles: tuple[Obstacle, ...] = Field((), alias="obstacle")

    @field_validator("leader_path", "obstacles", "leader_waypoints", mode="before")
    @classmethod
    def _tuple(cls, value: Any) -> Any:
        return tuple(value) if isinstance(value, list) else value

    @field_validator("leader_path")
    @classmethod
    def _ordered(cls, path: tuple[Segment, ...]) -> tuple[Segment, ...]:
        starts = [s.t_start_s for s in path]
        if starts != sorted(starts):
            raise ValueError("segments must be in order of t_start_s")
        return path


class _VesselTable(Model):
    """A ``[[vessel]]`` as the simulator reads it: its ``sim`` table, the rest is usvlink's."""

    model_config = ConfigDict(extra="ignore")
    sim: VesselSim


class _Document(Model):
    model_config = ConfigDict(extra="ignore")
    sim: SimSection
    vessel: tuple[_VesselTable, ...]

    @field_validator("vessel", mode="before")
    @classmethod
    def _tuple(cls, value: Any) -> Any:
        return tuple(value) if isinstance(value, list) else value


def set_key(doc: dict[str, Any], path: str, value: Any) -> None:
    """Set a dotted key (``controller.control_rate_hz``, ``vessel[1].sim.hull``, ``vessel[*].x``
    for every vessel) in a parsed scenario document, creating tables on the way."""
    parts = path.replace("]", "").replace("[", ".").split(".")
    nodes: list[Any] = [doc]
    for part in parts[:-1]:
        nxt: list[Any] = []
        for node in nodes:
            if isinstance(node, list):
                nxt.extend(node if part == "*" else [node[int(part)]])
            else:
                nxt.append(node.setdefault(part, {}))
        nodes = nxt
    last = parts[-1]
    for node in nodes:
        if isinstance(node, list):
            for k in range(len(node)) if last == "*" else [int(last)]:
                node[k] = value
        else:
            node[last] = value


class World:
    """A scenario as the simulator runs it: the fleet (``usvlink.scenario.Scenario``) and the
    simulator's own tables, vessels aligned by index."""

    def __init__(
        self,
        fleet: Scenario,
        sim: SimSection,
        vessels: tuple[VesselSim, ...],
        document: dict[str, Any] | None = None,
    ) -> None:
        self.fleet = fleet
        self.sim = sim
        self.vessels = vessels
        self.autopilot = sim.setup
        self.document = document or {}

    def variant(self, changes: Mapping[str, Any]) -> World:
        """The same scenario with dotted keys changed, validated again:
        ``world.variant({"controller.control_rate_hz": 50.0})``."""
        doc = copy.deepcopy(self.document)
        for key, value in changes.items():
            set_key(doc, key, value)
        return parse_world(doc, self.fleet.source)

    @property
    def name(self) -> str:
        return self.fleet.name

    def booted_apart(self) -> tuple[str, float] | None:
        """The first vessel whose autopilot booted before the run (``[vessel.sim]
        booted_before_s``): its key and value; None when they all boot at the start."""
        for k, v in enumerate(self.vessels):
            if v.booted_before_s:
                return f"vessel[{k}].sim.booted_before_s", v.booted_before_s
        return None

    @property
    def duration_s(self) -> float:
        return self.fleet.duration_s

    @property
    def control_rate_hz(self) -> float:
        return self.fleet.controller.control_rate_hz

    @property
    def log_rate_hz(self) -> float:
        rate = self.sim.log_rate_hz
        return self.control_rate_hz if rate is None else rate

    @property
    def offline_grid_hz(self) -> float:
        """The rate of ``sitl offline``'s sample grid: the control rate, or the physics rate
        when the autopilots' loop ticks fall between control samples (``loop_pattern``
        "off-grid": SCHED_LOOP_RATE 63 for 50 Hz), whose ticks the networked simulator takes at
        the first physics step at or after them (``sitl.clock.steps_until``)."""
        loop = autopilot_loop(self.autopilot.params)
        if loop_pattern(loop, self.control_rate_hz) == "off-grid":
            return self.sim.physics_rate_hz
        return self.control_rate_hz

    @property
    def obstacles(self) -> tuple[Obstacle, ...]:
        return self.sim.obstacles

    def resolved(self) -> dict[str, Any]:
        """Both sides with every default filled in, as plain data."""
        doc = self.fleet.model_dump(mode="json", by_alias=True)
        doc[SIMULATOR_KEY] = self.sim.model_dump(mode="json", by_alias=True)
        for table, sim in zip(doc["vessel"], self.vessels, strict=True):
            table[SIMULATOR_KEY] = sim.model_dump(mode="json")
        return doc

    def radio_range_m(self) -> float:
        if self.sim.radio.range_m is not None:
            return self.sim.radio.range_m
        ranges = [f.comm_range_m for f in self.fleet.followers]
        return min(ranges) if ranges else math.inf

    def initial_poses(self) -> dict[int, VesselPose]:
        return {v.id: s.initial.pose for v, s in zip(self.fleet.vessels, self.vessels, strict=True)}

    def obstacle_table(self) -> npt.NDArray[np.float64]:
        """Rows (north_m, east_m, radius_m) of every obstacle."""
        return np.array([(o.north_m, o.east_m, o.radius_m) for o in self.obstacles]).reshape(-1, 3)

    def zeta_m(self) -> npt.NDArray[np.float64]:
        """The true control-point offsets m23/m22 of every hull."""
        return np.array([control_point_offset_m(s.hull_params) for s in self.vessels])


def _check(world: World) -> None:
    """Rules across the two sides."""
    fleet, sim = world.fleet, world.sim
    control = fleet.controller.control_rate_hz
    ratio = sim.physics_rate_hz / control
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        raise ScenarioError(
            "sim.physics_rate_hz",
            f"must be a whole multiple of controller.control_rate_hz ({control}), "
            f"got {sim.physics_rate_hz}",
        )
    log_ratio = control / world.log_rate_hz
    if abs(log_ratio - round(log_ratio)) > 1e-9 or round(log_ratio) < 1:
        raise ScenarioError(
            "sim.log_rate_hz", f"must divide controller.control_rate_hz ({control}) evenly"
        )
    timing = sim.offline
    for key, value, rate, what in (
        ("leader_age_s", timing.leader_age_s, world.offline_grid_hz, "offline samples"),
        ("actuation_delay_s", timing.actuation_delay_s, sim.physics_rate_hz, "physics steps"),
    ):
        steps = value * rate
        if abs(steps - round(steps)) > 1e-6:
            raise ScenarioError(f"sim.offline.{key}", f"must be a whole number of {what}")
    if timing.actuation_delay_s * control >= 1.0:
        raise ScenarioError("sim.offline.actuation_delay_s", "must be below one control sample")
    if any(v.follower is None for v in fleet.vessels) and not (
        sim.leader_path or sim.leader_waypoints
    ):
        raise ScenarioError(
            "sim.leader_path",
            "a scenario with a leader needs at least one segment (or sim.leader_waypoints)",
        )
    for k, (v, s) in enumerate(zip(fleet.vessels, world.vessels, strict=True)):
        zeta = control_point_offset_m(s.hull_params)
        if abs(v.control_point_offset_m - zeta) > DEFAULT_ZETA_TOLERANCE_M:
            raise ScenarioError(
                f"vessel[{k}].control_point_offset_m",
                f"the {s.hull} hull's m23/m22 is {zeta!r}, got {v.control_point_offset_m!r}",
            )


def parse_world(doc: dict[str, Any], source: str = "") -> World:
    """Both sides of a parsed scenario document."""
    fleet = parse_scenario(doc, source)
    if SIMULATOR_KEY not in doc:
        raise ScenarioError(SIMULATOR_KEY, "missing required table (the simulator's settings)")
    parsed = validate(_Document, doc)
    world = World(fleet, parsed.sim, tuple(t.sim for t in parsed.vessel), doc)
    _check(world)
    return world


def load_world(path: str | Path) -> World:
    """Read and validate a whole scenario file for the simulator."""
    return parse_world(read_toml(path), source=str(path))
