"""Scenario files: TOML validated at load into frozen, typed configuration.

Every key is known: an unknown key, a missing required key or an out-of-range value raises
``ScenarioError`` naming the dotted key (``vessel[1].funnels.upper.initial``) and the reason.
Angles are radians unless the key says ``_deg``; everything else SI with the unit in the name.
See ``docs/scenario.md`` for the reference.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from usvlink.control.build import check_funnel_conditions
from usvlink.control.funnel import Funnel
from usvlink.errors import ScenarioError
from usvlink.geodesy import Datum
from usvlink.hull import HULL_PRESETS, HullParams

ROLE_LEADER = "leader"
ROLE_FOLLOWER = "follower"
AVOID_RADIUS_READINGS = ("largest", "conservative")


class _Table:
    """A TOML table that remembers which keys were read, so leftovers can be refused."""

    def __init__(self, data: Any, path: str) -> None:
        if not isinstance(data, dict):
            raise ScenarioError(path, f"expected a table, got {type(data).__name__}")
        self._data: dict[str, Any] = data
        self._path = path
        self._seen: set[str] = set()

    def key(self, name: str) -> str:
        return f"{self._path}.{name}" if self._path else name

    def names(self) -> list[str]:
        return list(self._data)

    def has(self, name: str) -> bool:
        return name in self._data

    def raw(self, name: str) -> Any:
        self._seen.add(name)
        return self._data[name]

    def table(self, name: str, required: bool = True) -> _Table | None:
        if name not in self._data:
            if required:
                raise ScenarioError(self.key(name), "missing required table")
            return None
        return _Table(self.raw(name), self.key(name))

    def tables(self, name: str) -> Iterator[_Table]:
        if name not in self._data:
            return
        items = self.raw(name)
        if not isinstance(items, list):
            raise ScenarioError(self.key(name), "expected an array of tables ([[...]])")
        for k, item in enumerate(items):
            yield _Table(item, f"{self.key(name)}[{k}]")

    def number(
        self,
        name: str,
        default: float | None = None,
        *,
        minimum: float | None = None,
        maximum: float | None = None,
        positive: bool = False,
    ) -> float:
        if name not in self._data:
            if default is None:
                raise ScenarioError(self.key(name), "missing required value")
            return default
        value = self.raw(name)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ScenarioError(self.key(name), f"expected a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise ScenarioError(self.key(name), f"must be finite, got {value!r}")
        if positive and value <= 0.0:
            raise ScenarioError(self.key(name), f"must be > 0, got {value!r}")
        if minimum is not None and value < minimum:
            raise ScenarioError(self.key(name), f"must be >= {minimum}, got {value!r}")
        if maximum is not None and value > maximum:
            raise ScenarioError(self.key(name), f"must be <= {maximum}, got {value!r}")
        return value

    def integer(self, name: str, default: int | None = None, *, minimum: int | None = None) -> int:
        if name not in self._data:
            if default is None:
                raise ScenarioError(self.key(name), "missing required value")
            return default
        value = self.raw(name)
        if isinstance(value, bool) or not isinstance(value, int):
            raise ScenarioError(self.key(name), f"expected an integer, got {value!r}")
        if minimum is not None and value < minimum:
            raise ScenarioError(self.key(name), f"must be >= {minimum}, got {value!r}")
        return value

    def string(self, name: str, default: str | None = None, choices: tuple[str, ...] = ()) -> str:
        if name not in self._data:
            if default is None:
                raise ScenarioError(self.key(name), "missing required value")
            return default
        value = self.raw(name)
        if not isinstance(value, str):
            raise ScenarioError(self.key(name), f"expected a string, got {value!r}")
        if choices and value not in choices:
            raise ScenarioError(
                self.key(name), f"must be one of {', '.join(choices)}; got {value!r}"
            )
        return value

    def boolean(self, name: str, default: bool) -> bool:
        if name not in self._data:
            return default
        value = self.raw(name)
        if not isinstance(value, bool):
            raise ScenarioError(self.key(name), f"expected true or false, got {value!r}")
        return value

    def angle(self, name: str, default: float | None = None) -> float:
        """An angle given as ``name_rad`` or ``name_deg``; returned in radians."""
        rad, deg = f"{name}_rad", f"{name}_deg"
        if rad in self._data and deg in self._data:
            raise ScenarioError(self.key(rad), f"give {rad} or {deg}, not both")
        if deg in self._data:
            return math.radians(self.number(deg))
        if rad in self._data or default is None:
            return self.number(rad, default)
        return default

    def finish(self) -> None:
        unknown = sorted(set(self._data) - self._seen)
        if unknown:
            raise ScenarioError(self.key(unknown[0]), "unknown key")


@dataclass(frozen=True)
class SimulationConfig:
    physics_rate_hz: float
    control_rate_hz: float
    log_rate_hz: float


@dataclass(frozen=True)
class ControllerOptions:
    """Options shared by every follower's controller."""

    z_limit: float
    avoid_radius_reading: str  # "largest" or "conservative" reading of l_a


#: Telemetry an autopilot can stream, by MAVLink message name.
TELEMETRY_MESSAGES = (
    "HEARTBEAT",
    "SYS_STATUS",
    "GLOBAL_POSITION_INT",
    "LOCAL_POSITION_NED",
    "ATTITUDE",
    "ODOMETRY",
    "VFR_HUD",
    "HOME_POSITION",
    "GPS_GLOBAL_ORIGIN",
    "SYSTEM_TIME",
)

DEFAULT_RATES_HZ: dict[str, float] = {
    "HEARTBEAT": 1.0,
    "SYS_STATUS": 1.0,
    "GLOBAL_POSITION_INT": 10.0,
    "LOCAL_POSITION_NED": 10.0,
    "ATTITUDE": 10.0,
    "ODOMETRY": 0.0,
    "VFR_HUD": 4.0,
    "HOME_POSITION": 0.2,
    "GPS_GLOBAL_ORIGIN": 0.2,
    "SYSTEM_TIME": 1.0,
}

DEFAULT_GCS_RATES_HZ: dict[str, float] = {
    "HEARTBEAT": 1.0,
    "SYS_STATUS": 1.0,
    "GLOBAL_POSITION_INT": 5.0,
    "LOCAL_POSITION_NED": 0.0,
    "ATTITUDE": 5.0,
    "ODOMETRY": 0.0,
    "VFR_HUD": 2.0,
    "HOME_POSITION": 0.2,
    "GPS_GLOBAL_ORIGIN": 0.2,
    "SYSTEM_TIME": 0.5,
}


@dataclass(frozen=True)
class Endpoint:
    host: str
    port: int

    def __str__(self) -> str:
        return f"{self.host}:{self.port}"


@dataclass(frozen=True)
class MavlinkConfig:
    """The simulated autopilots' MAVLink side (``[mavlink]``)."""

    bind_host: str = "127.0.0.1"
    port_base: int = 14540  # vessel i listens on port_base + i unless it sets mavlink_port
    gcs_output: Endpoint | None = Endpoint("127.0.0.1", 14550)  # fleet GCS stream
    setpoint_timeout_s: float = 1.0  # failsafe to HOLD after this long without a setpoint
    # (sysid, compid) allowed to command; compid -1 = any. The vessel's own companion
    # (its sysid, companion_compid) is always allowed.
    allowed_sources: tuple[tuple[int, int], ...] = ((255, -1), (245, -1))
    companion_compid: int = 191
    rates_hz: tuple[tuple[str, float], ...] = tuple(DEFAULT_RATES_HZ.items())
    gcs_rates_hz: tuple[tuple[str, float], ...] = tuple(DEFAULT_GCS_RATES_HZ.items())

    def rate_hz(self, name: str, gcs: bool = False) -> float:
        return dict(self.gcs_rates_hz if gcs else self.rates_hz)[name]


@dataclass(frozen=True)
class ZenohConfig:
    """``[zenoh]``: the sitl process hosts a router; everyone else connects to it."""

    router_listen: tuple[str, ...] = ("tcp/127.0.0.1:7447",)
    connect: tuple[str, ...] = ("tcp/127.0.0.1:7447",)


@dataclass(frozen=True)
class RadioConfig:
    """``[radio]``: which vessel hears which over the simulated radio."""

    range_m: float | None = None  # None: the smallest comm_range_m of the followers
    loss_probability: float = 0.0
    latency_s: float = 0.0
    seed: int = 1


@dataclass(frozen=True)
class SensorConfig:
    """``[sensors]``: each vessel's obstacle detections."""

    obstacle_range_m: float = 30.0
    obstacle_rate_hz: float = 20.0


@dataclass(frozen=True)
class CompanionConfig:
    """``[companion]``: the per-vessel controller processes."""

    start_s: float = 1.0  # telemetry time at which companions arm and the formation starts
    leader_max_age_s: float = 0.25  # leader state older than this is LINK_LOST
    hold_last_s: float = 0.25  # then the last command is held this long, then zero thrust
    obstacle_max_age_s: float = 1.0
    diag_rate_hz: float = 10.0
    receive_prefix: str = "sim/radio/{id}"  # "" on a real fleet (direct keys)


@dataclass(frozen=True)
class Pose:
    x_m: float
    y_m: float
    psi_rad: float
    u_mps: float = 0.0
    v_mps: float = 0.0
    r_radps: float = 0.0


@dataclass(frozen=True)
class FollowerGains:
    k_distance: float
    k_bearing: float
    k_heading: float
    k_surge: float
    k_sway: float
    k_yaw_rate: float
    eta_decay_per_s: float
    gamma_theta_s: float
    gamma_psi_s: float
    gamma_o1_m: float
    gamma_o2_rad: float
    gamma_a: float
    gamma_b_m: float


@dataclass(frozen=True)
class FunnelSet:
    upper: Funnel
    lower: Funnel
    bearing: Funnel
    heading: Funnel
    surge: Funnel
    sway: Funnel
    yaw_rate: Funnel


@dataclass(frozen=True)
class FollowerConfig:
    leader_id: int
    desired_distance_m: float
    desired_bearing_rad: float
    min_separation_m: float  # R_i,m
    comm_range_m: float  # L_i
    avoidance: bool
    gains: FollowerGains
    funnels: FunnelSet


@dataclass(frozen=True)
class DisturbanceConfig:
    """Per-DOF (surge, sway, yaw) accelerations; all zero means none."""

    constant: tuple[float, float, float] = (0.0, 0.0, 0.0)
    amplitude: tuple[float, float, float] = (0.0, 0.0, 0.0)
    period_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    phase_rad: tuple[float, float, float] = (0.0, 0.0, 0.0)
    walk_sigma: tuple[float, float, float] = (0.0, 0.0, 0.0)
    walk_bound: tuple[float, float, float] = (0.0, 0.0, 0.0)
    seed: int = 0


@dataclass(frozen=True)
class VesselConfig:
    id: int
    role: str
    hull_preset: str
    hull: HullParams
    initial: Pose
    max_surge_force_n: float
    max_yaw_moment_nm: float
    disturbance: DisturbanceConfig
    follower: FollowerConfig | None
    mavlink_port: int | None = None

    @property
    def sysid(self) -> int:
        """MAVLink system id: vessel id + 1 (sysid 0 is broadcast)."""
        return self.id + 1


@dataclass(frozen=True)
class ScheduleSegment:
    t_start_s: float
    surge_mps: float
    sway_mps: float
    yaw_rate_radps: float
    yaw_rate_amplitude_radps: float
    yaw_rate_omega_radps: float


@dataclass(frozen=True)
class ObstacleConfig:
    id: int
    x_m: float
    y_m: float
    radius_m: float


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    duration_s: float
    datum: Datum
    simulation: SimulationConfig
    controller: ControllerOptions
    vessels: tuple[VesselConfig, ...]
    leader_path: tuple[ScheduleSegment, ...]
    obstacles: tuple[ObstacleConfig, ...]
    allow_funnel_condition_violation: bool
    mavlink: MavlinkConfig = MavlinkConfig()
    zenoh: ZenohConfig = ZenohConfig()
    radio: RadioConfig = RadioConfig()
    sensors: SensorConfig = SensorConfig()
    companion: CompanionConfig = CompanionConfig()
    source: str = field(default="", compare=False)

    def radio_range_m(self) -> float:
        if self.radio.range_m is not None:
            return self.radio.range_m
        ranges = [v.follower.comm_range_m for v in self.vessels if v.follower is not None]
        return min(ranges) if ranges else math.inf

    def mavlink_port(self, vessel_id: int) -> int:
        v = self.vessel(vessel_id)
        return v.mavlink_port if v.mavlink_port is not None else self.mavlink.port_base + v.id

    def vessel(self, vessel_id: int) -> VesselConfig:
        for v in self.vessels:
            if v.id == vessel_id:
                return v
        raise KeyError(vessel_id)

    def index_of(self, vessel_id: int) -> int:
        for k, v in enumerate(self.vessels):
            if v.id == vessel_id:
                return k
        raise KeyError(vessel_id)

    @property
    def followers(self) -> tuple[VesselConfig, ...]:
        return tuple(v for v in self.vessels if v.follower is not None)


def _funnel(t: _Table, name: str) -> Funnel:
    ft = t.table(name)
    assert ft is not None
    f = Funnel(
        ft.number("initial", positive=True),
        ft.number("final", positive=True),
        ft.number("decay_per_s", positive=True),
    )
    ft.finish()
    if f.final >= f.initial:
        raise ScenarioError(ft.key("final"), f"must be below initial ({f.initial}), got {f.final}")
    return f


def _triple(t: _Table, name: str) -> tuple[float, float, float]:
    if not t.has(name):
        return (0.0, 0.0, 0.0)
    value = t.raw(name)
    if (
        not isinstance(value, list)
        or len(value) != 3
        or not all(isinstance(x, int | float) and not isinstance(x, bool) for x in value)
    ):
        raise ScenarioError(t.key(name), f"expected [surge, sway, yaw] numbers, got {value!r}")
    if not all(math.isfinite(float(x)) for x in value):
        raise ScenarioError(t.key(name), "must be finite")
    return (float(value[0]), float(value[1]), float(value[2]))


def _disturbance(t: _Table | None) -> DisturbanceConfig:
    if t is None:
        return DisturbanceConfig()
    cfg = DisturbanceConfig(
        constant=_triple(t, "constant"),
        amplitude=_triple(t, "amplitude"),
        period_s=_triple(t, "period_s"),
        phase_rad=_triple(t, "phase_rad"),
        walk_sigma=_triple(t, "walk_sigma"),
        walk_bound=_triple(t, "walk_bound"),
        seed=t.integer("seed", 0, minimum=0),
    )
    for k in range(3):
        if cfg.amplitude[k] != 0.0 and cfg.period_s[k] <= 0.0:
            raise ScenarioError(t.key("period_s"), "must be > 0 where amplitude is non-zero")
        if cfg.walk_sigma[k] < 0.0 or cfg.walk_bound[k] < 0.0:
            raise ScenarioError(t.key("walk_sigma"), "walk_sigma and walk_bound must be >= 0")
        if cfg.walk_sigma[k] > 0.0 and cfg.walk_bound[k] <= 0.0:
            raise ScenarioError(t.key("walk_bound"), "must be > 0 where walk_sigma is non-zero")
    t.finish()
    return cfg


def _follower(t: _Table) -> FollowerConfig:
    g = t.table("gains")
    assert g is not None
    gains = FollowerGains(
        k_distance=g.number("k_distance", positive=True),
        k_bearing=g.number("k_bearing", positive=True),
        k_heading=g.number("k_heading", positive=True),
        k_surge=g.number("k_surge", positive=True),
        k_sway=g.number("k_sway", positive=True),
        k_yaw_rate=g.number("k_yaw_rate", positive=True),
        eta_decay_per_s=g.number("eta_decay_per_s", positive=True),
        gamma_theta_s=g.number("gamma_theta_s", positive=True),
        gamma_psi_s=g.number("gamma_psi_s", positive=True),
        gamma_o1_m=g.number("gamma_o1_m", positive=True),
        gamma_o2_rad=g.number("gamma_o2_rad", positive=True),
        gamma_a=g.number("gamma_a", positive=True),
        gamma_b_m=g.number("gamma_b_m", positive=True),
    )
    g.finish()
    ft = t.table("funnels")
    assert ft is not None
    funnels = FunnelSet(
        upper=_funnel(ft, "upper"),
        lower=_funnel(ft, "lower"),
        bearing=_funnel(ft, "bearing"),
        heading=_funnel(ft, "heading"),
        surge=_funnel(ft, "surge"),
        sway=_funnel(ft, "sway"),
        yaw_rate=_funnel(ft, "yaw_rate"),
    )
    ft.finish()
    if funnels.bearing.initial > math.pi + 1e-12:
        raise ScenarioError(ft.key("bearing.initial"), "must be <= pi (condition 21)")
    desired_distance = t.number("desired_distance_m", positive=True)
    min_sep = t.number("min_separation_m", positive=True)
    comm = t.number("comm_range_m", positive=True)
    bearing = t.angle("desired_bearing")
    if not -math.pi / 2 < bearing < math.pi / 2:
        raise ScenarioError(
            t.key("desired_bearing_rad"), "must lie in (-pi/2, pi/2) (Assumption 4)"
        )
    if not min_sep < desired_distance < comm:
        raise ScenarioError(
            t.key("desired_distance_m"),
            f"must lie between min_separation_m ({min_sep}) and comm_range_m ({comm}) "
            "(Assumption 4)",
        )
    return FollowerConfig(
        leader_id=t.integer("leader", minimum=0),
        desired_distance_m=desired_distance,
        desired_bearing_rad=bearing,
        min_separation_m=min_sep,
        comm_range_m=comm,
        avoidance=t.boolean("avoidance", True),
        gains=gains,
        funnels=funnels,
    )


def _vessel(t: _Table) -> VesselConfig:
    vid = t.integer("id", minimum=0)
    preset = t.string("hull", "cybership2_2005", tuple(HULL_PRESETS))
    init = t.table("initial")
    assert init is not None
    pose = Pose(
        x_m=init.number("x_m"),
        y_m=init.number("y_m"),
        psi_rad=init.angle("psi", 0.0),
        u_mps=init.number("u_mps", 0.0),
        v_mps=init.number("v_mps", 0.0),
        r_radps=init.number("r_radps", 0.0),
    )
    init.finish()
    role = t.string("role", ROLE_FOLLOWER, (ROLE_LEADER, ROLE_FOLLOWER))
    cfg = VesselConfig(
        id=vid,
        role=role,
        hull_preset=preset,
        hull=HULL_PRESETS[preset],
        initial=pose,
        max_surge_force_n=t.number("max_surge_force_n", positive=True),
        max_yaw_moment_nm=t.number("max_yaw_moment_nm", positive=True),
        disturbance=_disturbance(t.table("disturbance", required=False)),
        follower=_follower(t) if role == ROLE_FOLLOWER else None,
        mavlink_port=t.integer("mavlink_port", minimum=1) if t.has("mavlink_port") else None,
    )
    if cfg.mavlink_port is not None and cfg.mavlink_port > 65535:
        raise ScenarioError(t.key("mavlink_port"), "must be a UDP port (<= 65535)")
    t.finish()
    return cfg


def _segment(t: _Table) -> ScheduleSegment:
    period = t.number("yaw_rate_period_s", 0.0, minimum=0.0)
    amp = t.number("yaw_rate_amplitude_radps", 0.0)
    if amp != 0.0 and period <= 0.0:
        raise ScenarioError(t.key("yaw_rate_period_s"), "must be > 0 when an amplitude is given")
    seg = ScheduleSegment(
        t_start_s=t.number("t_start_s", minimum=0.0),
        surge_mps=t.number("surge_mps"),
        sway_mps=t.number("sway_mps", 0.0),
        yaw_rate_radps=t.number("yaw_rate_radps", 0.0),
        yaw_rate_amplitude_radps=amp,
        yaw_rate_omega_radps=2.0 * math.pi / period if period > 0.0 else 0.0,
    )
    t.finish()
    return seg


def parse_scenario(data: dict[str, Any], source: str = "") -> Scenario:
    """Validate a parsed TOML document into a ``Scenario``."""
    root = _Table(data, "")
    head = root.table("scenario")
    assert head is not None
    name = head.string("name")
    description = head.string("description", "")
    duration = head.number("duration_s", positive=True)
    datum = Datum(
        lat_deg=head.number("datum_lat_deg", 63.4305, minimum=-90.0, maximum=90.0),
        lon_deg=head.number("datum_lon_deg", 10.3951, minimum=-180.0, maximum=180.0),
        alt_m=head.number("datum_alt_m", 0.0),
    )
    head.finish()

    sim_t = root.table("simulation")
    assert sim_t is not None
    control = sim_t.number("control_rate_hz", positive=True)
    physics = sim_t.number("physics_rate_hz", positive=True)
    sim = SimulationConfig(
        physics_rate_hz=physics,
        control_rate_hz=control,
        log_rate_hz=sim_t.number("log_rate_hz", control, positive=True),
    )
    sim_t.finish()
    ratio = sim.physics_rate_hz / sim.control_rate_hz
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        raise ScenarioError(
            "simulation.physics_rate_hz",
            f"must be a whole multiple of control_rate_hz ({control}), got {physics}",
        )
    lratio = sim.control_rate_hz / sim.log_rate_hz
    if abs(lratio - round(lratio)) > 1e-9 or round(lratio) < 1:
        raise ScenarioError(
            "simulation.log_rate_hz", f"must divide control_rate_hz ({control}) evenly"
        )

    ctl_t = root.table("controller", required=False) or _Table({}, "controller")
    options = ControllerOptions(
        z_limit=ctl_t.number("z_limit", 1.0 - 1e-9, minimum=0.5),
        avoid_radius_reading=ctl_t.string("avoid_radius_reading", "largest", AVOID_RADIUS_READINGS),
    )
    if options.z_limit >= 1.0:
        raise ScenarioError("controller.z_limit", "must be below 1")
    ctl_t.finish()

    vessels = tuple(_vessel(t) for t in root.tables("vessel"))
    if not vessels:
        raise ScenarioError("vessel", "a scenario needs at least one [[vessel]]")
    ids = [v.id for v in vessels]
    for k, vid in enumerate(ids):
        if vid in ids[:k]:
            raise ScenarioError(f"vessel[{k}].id", f"duplicate vessel id {vid}")
    for k, v in enumerate(vessels):
        if v.follower is not None:
            if v.follower.leader_id not in ids:
                raise ScenarioError(
                    f"vessel[{k}].leader", f"no vessel with id {v.follower.leader_id}"
                )
            if v.follower.leader_id == v.id:
                raise ScenarioError(f"vessel[{k}].leader", "a vessel cannot follow itself")
    _check_tree(vessels)

    path = tuple(_segment(t) for t in root.tables("leader_path"))
    starts = [s.t_start_s for s in path]
    if starts != sorted(starts):
        raise ScenarioError("leader_path", "segments must be in order of t_start_s")
    if any(v.role == ROLE_LEADER for v in vessels) and not path:
        raise ScenarioError("leader_path", "a scenario with a leader needs at least one segment")

    obstacles = []
    for k, t in enumerate(root.tables("obstacle")):
        obstacles.append(
            ObstacleConfig(
                id=t.integer("id", k + 1, minimum=0),
                x_m=t.number("x_m"),
                y_m=t.number("y_m"),
                radius_m=t.number("radius_m", 0.0, minimum=0.0),
            )
        )
        t.finish()

    mavlink = _mavlink(root.table("mavlink", required=False) or _Table({}, "mavlink"))
    ports = [v.mavlink_port or mavlink.port_base + v.id for v in vessels]
    for k, port in enumerate(ports):
        if port > 65535:
            raise ScenarioError(f"vessel[{k}]", f"MAVLink port {port} is beyond 65535")
        if port in ports[:k]:
            raise ScenarioError(f"vessel[{k}].mavlink_port", f"port {port} is used twice")

    zenoh_cfg = _zenoh(root.table("zenoh", required=False) or _Table({}, "zenoh"))
    radio = _radio(root.table("radio", required=False) or _Table({}, "radio"))
    sensors_t = root.table("sensors", required=False) or _Table({}, "sensors")
    sensors = SensorConfig(
        obstacle_range_m=sensors_t.number("obstacle_range_m", 30.0, positive=True),
        obstacle_rate_hz=sensors_t.number("obstacle_rate_hz", 20.0, positive=True),
    )
    sensors_t.finish()
    companion = _companion(root.table("companion", required=False) or _Table({}, "companion"))

    checks = root.table("checks", required=False) or _Table({}, "checks")
    allow = checks.boolean("allow_funnel_condition_violation", False)
    checks.finish()
    root.finish()
    return Scenario(
        name=name,
        description=description,
        duration_s=duration,
        datum=datum,
        simulation=sim,
        controller=options,
        vessels=vessels,
        leader_path=path,
        obstacles=tuple(obstacles),
        allow_funnel_condition_violation=allow,
        mavlink=mavlink,
        zenoh=zenoh_cfg,
        radio=radio,
        sensors=sensors,
        companion=companion,
        source=source,
    )


def _endpoint(t: _Table, name: str, default: Endpoint | None) -> Endpoint | None:
    if not t.has(name):
        return default
    text = t.string(name)
    if text == "":
        return None
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) <= 65535:
        raise ScenarioError(t.key(name), f"expected host:port, got {text!r}")
    return Endpoint(host, int(port))


def _rates(t: _Table | None, defaults: dict[str, float]) -> tuple[tuple[str, float], ...]:
    rates = dict(defaults)
    if t is not None:
        for name in t.names():
            if name not in TELEMETRY_MESSAGES:
                known = ", ".join(TELEMETRY_MESSAGES)
                raise ScenarioError(t.key(name), f"unknown telemetry message; known: {known}")
            rates[name] = t.number(name, minimum=0.0, maximum=2000.0)
        t.finish()
    return tuple(rates.items())


def _mavlink(t: _Table) -> MavlinkConfig:
    d = MavlinkConfig()
    sources = d.allowed_sources
    if t.has("allowed_sources"):
        raw = t.raw("allowed_sources")
        if not isinstance(raw, list) or not all(
            isinstance(p, list)
            and len(p) == 2
            and all(isinstance(x, int) and not isinstance(x, bool) for x in p)
            and 1 <= p[0] <= 255
            and -1 <= p[1] <= 255
            for p in raw
        ):
            raise ScenarioError(
                t.key("allowed_sources"), "expected [[sysid, compid], ...], compid -1 for any"
            )
        sources = tuple((int(p[0]), int(p[1])) for p in raw)
    cfg = MavlinkConfig(
        bind_host=t.string("bind_host", d.bind_host),
        port_base=t.integer("port_base", d.port_base, minimum=1),
        gcs_output=_endpoint(t, "gcs_output", d.gcs_output),
        setpoint_timeout_s=t.number("setpoint_timeout_s", d.setpoint_timeout_s, positive=True),
        allowed_sources=sources,
        companion_compid=t.integer("companion_compid", d.companion_compid, minimum=1),
        rates_hz=_rates(t.table("rates_hz", required=False), DEFAULT_RATES_HZ),
        gcs_rates_hz=_rates(t.table("gcs_rates_hz", required=False), DEFAULT_GCS_RATES_HZ),
    )
    t.finish()
    return cfg


def _endpoints(t: _Table, name: str, default: tuple[str, ...]) -> tuple[str, ...]:
    if not t.has(name):
        return default
    raw = t.raw(name)
    if isinstance(raw, str):
        raw = [raw]
    if not isinstance(raw, list) or not all(isinstance(e, str) and "/" in e for e in raw):
        raise ScenarioError(t.key(name), 'expected Zenoh endpoints like ["tcp/127.0.0.1:7447"]')
    return tuple(raw)


def _zenoh(t: _Table) -> ZenohConfig:
    d = ZenohConfig()
    cfg = ZenohConfig(
        router_listen=_endpoints(t, "router_listen", d.router_listen),
        connect=_endpoints(t, "connect", d.connect),
    )
    t.finish()
    return cfg


def _radio(t: _Table) -> RadioConfig:
    cfg = RadioConfig(
        range_m=t.number("range_m", positive=True) if t.has("range_m") else None,
        loss_probability=t.number("loss_probability", 0.0, minimum=0.0, maximum=1.0),
        latency_s=t.number("latency_s", 0.0, minimum=0.0, maximum=10.0),
        seed=t.integer("seed", 1, minimum=0),
    )
    t.finish()
    return cfg


def _companion(t: _Table) -> CompanionConfig:
    d = CompanionConfig()
    cfg = CompanionConfig(
        start_s=t.number("start_s", d.start_s, minimum=0.0),
        leader_max_age_s=t.number("leader_max_age_s", d.leader_max_age_s, positive=True),
        hold_last_s=t.number("hold_last_s", d.hold_last_s, minimum=0.0),
        obstacle_max_age_s=t.number("obstacle_max_age_s", d.obstacle_max_age_s, positive=True),
        diag_rate_hz=t.number("diag_rate_hz", d.diag_rate_hz, positive=True, maximum=200.0),
        receive_prefix=t.string("receive_prefix", d.receive_prefix),
    )
    t.finish()
    return cfg


def _check_tree(vessels: tuple[VesselConfig, ...]) -> None:
    """The leader graph must be a tree rooted at leaders (no cycles)."""
    leader_of = {v.id: v.follower.leader_id for v in vessels if v.follower is not None}
    for k, v in enumerate(vessels):
        seen = {v.id}
        node = v.id
        while node in leader_of:
            node = leader_of[node]
            if node in seen:
                raise ScenarioError(f"vessel[{k}].leader", "the leader graph has a cycle")
            seen.add(node)


def load_scenario(path: str | Path) -> Scenario:
    """Read, parse and validate a scenario file; checks the paper's funnel conditions too."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ScenarioError(str(p), f"cannot read scenario file: {exc.strerror}") from exc
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(str(p), f"not valid TOML: {exc}") from exc
    scenario = parse_scenario(data, source=str(p))
    check_funnel_conditions(scenario)
    return scenario
