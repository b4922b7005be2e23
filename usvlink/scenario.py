"""What a companion computer knows of its fleet: the scenario file's companion-side sections.

A scenario file describes a whole run; this module reads the part a companion on a real vessel
needs: the run's name and datum, the controller's options, each vessel's formation design
(leader, desired distance and bearing, R_m, L, gains, funnels, actuator limits, the control-point
offset zeta = m23/m22), the MAVLink and Zenoh endpoints and the companion's timing. The table
``sim`` and each vessel's ``sim`` table belong to a simulator (``sitl.scenario`` reads them); a
companion skips them, and a real fleet's file has none.

Every key is known: an unknown key, a missing required key or an out-of-range value raises
``ScenarioError`` naming the dotted key (``vessel[1].funnels.upper.final``) and the reason. Angles
are radians unless the key says ``_deg``; everything else SI with the unit in the name. Loading a
scenario never runs the controller: the paper's start conditions are ``usvlink.control.conditions``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import Annotated, Any, Literal, Self

from pydantic import Discriminator, Field, Tag, ValidationInfo, field_validator, model_validator

from usvlink.errors import ScenarioError
from usvlink.geodesy import Datum
from usvlink.validation import (
    Model,
    NonNegative,
    Port,
    Positive,
    Strings,
    angle_from_degrees,
    read_toml,
    validate,
)

#: The key a simulator owns, at the top level and in every ``[[vessel]]``.
SIMULATOR_KEY = "sim"
DEFAULT_DATUM = Datum(63.4305, 10.3951, 0.0)
#: Largest |z| fed to eps = ln((1+z)/(1-z)); eps(1 - 1e-9) = 21.4.
DEFAULT_Z_LIMIT = 1.0 - 1e-9


class Role(StrEnum):
    LEADER = "leader"
    FOLLOWER = "follower"


class AvoidRadiusReading(StrEnum):
    """Which reading of l_a gives R_b (docs/controller.md)."""

    LARGEST = "largest"
    CONSERVATIVE = "conservative"


@dataclass(frozen=True)
class Endpoint:
    host: str
    port: int

    def __str__(self) -> str:
        return f"{self.host}:{self.port}"

    @classmethod
    def parse(cls, text: str) -> Endpoint:
        host, sep, port = text.rpartition(":")
        if not sep or not host or not port.isdigit() or not 0 < int(port) <= 65535:
            raise ValueError(f"expected host:port, got {text!r}")
        return cls(host, int(port))


class Head(Model):
    """``[scenario]``."""

    name: str
    description: str = ""
    duration_s: Positive
    datum_lat_deg: float = Field(DEFAULT_DATUM.lat_deg, ge=-90.0, le=90.0)
    datum_lon_deg: float = Field(DEFAULT_DATUM.lon_deg, ge=-180.0, le=180.0)
    datum_alt_m: float = 0.0


class ControllerOptions(Model):
    """``[controller]``: options shared by every follower's controller."""

    control_rate_hz: Positive
    z_limit: float = Field(DEFAULT_Z_LIMIT, ge=0.5, lt=1.0)
    avoid_radius_reading: Annotated[AvoidRadiusReading, Field(strict=False)] = (
        AvoidRadiusReading.LARGEST
    )
    #: When set, each follower's outer gains k1-k3 are scaled down by one factor, so that its
    #: distance and heading loops remove at most this much of their error per control sample
    #: (``usvlink.control.sampling``); below 2, where a forward-Euler loop stops converging.
    outer_gain_per_sample_max: float | None = Field(None, gt=0.0, lt=2.0)


class FunnelSpec(Model):
    """rho(t) = (initial - final) exp(-decay_per_s t) + final."""

    initial: Positive
    final: Positive
    decay_per_s: Positive

    @field_validator("final")
    @classmethod
    def _narrows(cls, final: float, info: ValidationInfo) -> float:
        initial = info.data.get("initial")
        if initial is not None and final >= initial:
            raise ValueError(f"must be below initial ({initial}), got {final}")
        return final


class FunnelSet(Model):
    upper: FunnelSpec  # rho^U_ij,1
    lower: FunnelSpec  # rho^L_ij,1
    bearing: FunnelSpec  # rho_ij,2
    heading: FunnelSpec  # rho_ij,3
    surge: FunnelSpec  # rho_i,4
    sway: FunnelSpec  # rho_i,5
    yaw_rate: FunnelSpec  # rho_i,6

    @field_validator("bearing")
    @classmethod
    def _bearing_within_pi(cls, f: FunnelSpec) -> FunnelSpec:
        if f.initial > math.pi + 1e-12:
            raise ValueError(f"initial must be <= pi (condition 21), got {f.initial}")
        return f


class FollowerGains(Model):
    """k_i,1..6, lambda_i and the filter and avoidance constants (paper symbols)."""

    k_distance: Positive
    k_bearing: Positive
    k_heading: Positive
    k_surge: Positive
    k_sway: Positive
    k_yaw_rate: Positive
    eta_decay_per_s: Positive
    gamma_theta_s: Positive
    gamma_psi_s: Positive
    gamma_o1_m: Positive
    gamma_o2_rad: Positive
    gamma_a: Positive
    gamma_b_m: Positive


class _VesselBase(Model):
    id: int = Field(ge=0)
    max_surge_force_n: Positive
    max_yaw_moment_nm: Positive
    control_point_offset_m: float  # zeta = m23 / m22 of this hull
    # the hull's m11 = m - X_udot and m33 = Iz - N_rdot for the controller's sampled-data
    # authority limit (docs/controller.md); unset: the paper's law, uncapped
    surge_inertia_kg: Positive | None = None
    yaw_inertia_kgm2: Positive | None = None
    mavlink_port: Port | None = None

    @property
    def sysid(self) -> int:
        """MAVLink system id: vessel id + 1 (sysid 0 is broadcast)."""
        return self.id + 1


class LeaderVessel(_VesselBase):
    """The global leader: it sails its own path; its companion only publishes its state."""

    role: Literal[Role.LEADER]

    @property
    def follower(self) -> None:
        return None


class FollowerVessel(_VesselBase):
    """A follower i of leader j and its design (Assumption 4: R_m < l_r < L)."""

    role: Literal[Role.FOLLOWER] = Role.FOLLOWER
    leader_id: int = Field(alias="leader", ge=0)
    min_separation_m: Positive  # R_i,m
    comm_range_m: Positive  # L_i
    desired_distance_m: Positive  # l_ij,r
    desired_bearing_rad: float  # theta_ij,r
    avoidance: bool = True
    gains: FollowerGains
    funnels: FunnelSet

    @model_validator(mode="before")
    @classmethod
    def _degrees(cls, data: Any) -> Any:
        return angle_from_degrees(data, "desired_bearing")

    @field_validator("desired_distance_m")
    @classmethod
    def _between_bounds(cls, value: float, info: ValidationInfo) -> float:
        low, high = info.data.get("min_separation_m"), info.data.get("comm_range_m")
        if low is not None and high is not None and not low < value < high:
            raise ValueError(
                f"must lie between min_separation_m ({low}) and comm_range_m ({high}) "
                "(Assumption 4)"
            )
        return value

    @field_validator("desired_bearing_rad")
    @classmethod
    def _bearing_ahead(cls, value: float) -> float:
        if not -math.pi / 2 < value < math.pi / 2:
            raise ValueError("must lie in (-pi/2, pi/2) (Assumption 4)")
        return value

    @property
    def follower(self) -> Self:
        """The follower design of this vessel (None on a leader)."""
        return self


def _role(data: Any) -> str:
    if isinstance(data, dict):
        return str(data.get("role", Role.FOLLOWER))
    return str(getattr(data, "role", Role.FOLLOWER))


Vessel = Annotated[
    Annotated[LeaderVessel, Tag(Role.LEADER.value)]
    | Annotated[FollowerVessel, Tag(Role.FOLLOWER.value)],
    Discriminator(_role),
]


class MavlinkConfig(Model):
    """``[mavlink]``: where the autopilots are and who the companion is on MAVLink."""

    host: str = "127.0.0.1"
    port_base: Port = 14540  # vessel i at port_base + i unless it sets mavlink_port
    gcs_output: str = "127.0.0.1:14550"  # fleet GCS stream ("" for none)
    # the dashboard's own copy of that stream while ``sitl fleet`` shows it, so the operator's
    # ground station keeps gcs_output (14550) to itself ("" for none)
    dashboard_output: str = "127.0.0.1:14551"
    # who the companion is on MAVLink: a ground-station system id, as ArduPilot takes
    # setpoints only from one (MAV_GCS_SYSID, default 255), and MAV_COMP_ID_ONBOARD_COMPUTER
    companion_sysid: int = Field(255, ge=1, le=255)
    companion_compid: int = Field(191, ge=1, le=255)
    # MAVLink 2 signing: vessel-<id>.key files (64 hex digits) in this directory, relative to
    # the scenario file; "" for none
    signing_key_dir: str = ""

    @field_validator("gcs_output", "dashboard_output")
    @classmethod
    def _endpoint(cls, text: str) -> str:
        if text:
            Endpoint.parse(text)
        return text

    @property
    def gcs_endpoint(self) -> Endpoint | None:
        return Endpoint.parse(self.gcs_output) if self.gcs_output else None

    @property
    def dashboard_endpoint(self) -> Endpoint | None:
        return Endpoint.parse(self.dashboard_output) if self.dashboard_output else None


class ZenohConfig(Model):
    """``[zenoh]``: the routers a companion or dashboard connects to."""

    connect: Strings = ("tcp/127.0.0.1:7447",)

    @field_validator("connect")
    @classmethod
    def _locators(cls, value: tuple[str, ...]) -> tuple[str, ...]:
        if not all("/" in e for e in value):
            raise ValueError('expected Zenoh endpoints like ["tcp/127.0.0.1:7447"]')
        return value


class CompanionConfig(Model):
    """``[companion]``: the per-vessel controller processes."""

    start_s: NonNegative = 1.0  # telemetry time at which companions arm and the run starts
    leader_max_age_s: Positive = 0.25  # leader state older than this is LINK_LOST
    #: bring the leader's state to this vessel's sample time over its age, at the leader's
    #: own velocities (usvlink.control.prediction); false: use it as it arrived
    predict_leader: bool = True
    #: bring the own state to the instant the sample's command acts, over the delay the
    #: companion measures (usvlink.companion.actuation) plus ``unseen_delay_s``, under the
    #: commands still acting (usvlink.control.prediction.predict_own_over); not in lockstep,
    #: where a command acts at its sample
    predict_own: bool = False
    #: the share of that delay the companion cannot see: the link to the autopilot and the
    #: wait for the autopilot to take the setpoint (half a physics step in the simulator; on
    #: a Rover the mean wait for its 50 Hz read_radio, 10 ms, and the serial transfer)
    unseen_delay_s: NonNegative = Field(0.0005, le=0.1)
    hold_last_s: NonNegative = 0.25  # then the last command is held this long, then zero
    obstacle_max_age_s: Positive = 1.0
    diag_rate_hz: Positive = Field(10.0, le=200.0)
    router_timeout_s: Positive = 30.0  # no Zenoh router within this: exit 2
    receive_prefix: str = "sim/radio/{id}"  # "" on a real fleet (direct keys)
    # what a companion believes of any vessel's state, its own telemetry included
    future_tolerance_s: NonNegative = 0.05  # a stamp this far ahead of its clock is taken
    max_position_m: Positive = 100_000.0  # |north|, |east| in the fleet frame
    max_speed_mps: Positive = 20.0
    max_yaw_rate_radps: Positive = 10.0


class Checks(Model):
    """``[checks]``."""

    allow_funnel_condition_violation: bool = False


class Scenario(Model):
    """The companion-side scenario: everything but the simulator's tables."""

    head: Head = Field(alias="scenario")
    controller: ControllerOptions
    vessels: Annotated[tuple[Vessel, ...], Field(alias="vessel", min_length=1)]
    mavlink: MavlinkConfig = MavlinkConfig()
    zenoh: ZenohConfig = ZenohConfig()
    companion: CompanionConfig = CompanionConfig()
    checks: Checks = Checks()
    source: str = Field("", exclude=True)

    @field_validator("vessels", mode="before")
    @classmethod
    def _tuple(cls, value: Any) -> Any:
        return tuple(value) if isinstance(value, list) else value

    @property
    def name(self) -> str:
        return self.head.name

    @property
    def duration_s(self) -> float:
        return self.head.duration_s

    @property
    def datum(self) -> Datum:
        h = self.head
        return Datum(h.datum_lat_deg, h.datum_lon_deg, h.datum_alt_m)

    @property
    def followers(self) -> tuple[FollowerVessel, ...]:
        return tuple(v for v in self.vessels if isinstance(v, FollowerVessel))

    def vessel(self, vessel_id: int) -> LeaderVessel | FollowerVessel:
        return self.vessels[self.index_of(vessel_id)]

    def index_of(self, vessel_id: int) -> int:
        for k, v in enumerate(self.vessels):
            if v.id == vessel_id:
                return k
        raise KeyError(vessel_id)

    def signing_key_file(self, vessel_id: int) -> Path | None:
        """Where the vessel's MAVLink signing key is, if the scenario names a key directory."""
        key_dir = self.mavlink.signing_key_dir
        if not key_dir:
            return None
        base = Path(self.source).parent if self.source else Path()
        return base / key_dir / f"vessel-{vessel_id}.key"

    def mavlink_port(self, vessel_id: int) -> int:
        v = self.vessel(vessel_id)
        return v.mavlink_port if v.mavlink_port is not None else self.mavlink.port_base + v.id


def _check_fleet(s: Scenario) -> None:
    """Rules across vessels: unique ids and ports, leaders that exist, no cycles."""
    ids = [v.id for v in s.vessels]
    for k, vid in enumerate(ids):
        if vid in ids[:k]:
            raise ScenarioError(f"vessel[{k}].id", f"duplicate vessel id {vid}")
    leader_of = {v.id: v.leader_id for v in s.followers}
    for k, v in enumerate(s.vessels):
        if v.follower is None:
            continue
        if v.follower.leader_id not in ids:
            raise ScenarioError(f"vessel[{k}].leader", f"no vessel with id {v.follower.leader_id}")
        seen, node = {v.id}, v.id
        while node in leader_of:
            node = leader_of[node]
            if node in seen:
                raise ScenarioError(f"vessel[{k}].leader", "the leader graph has a cycle")
            seen.add(node)
    ports: list[int] = []
    for k, v in enumerate(s.vessels):
        port = s.mavlink_port(v.id)
        if port > 65535:
            raise ScenarioError(f"vessel[{k}]", f"MAVLink port {port} is beyond 65535")
        if port in ports:
            raise ScenarioError(f"vessel[{k}].mavlink_port", f"port {port} is used twice")
        ports.append(port)


def without_simulator(doc: dict[str, Any]) -> dict[str, Any]:
    """The document less the simulator's tables (top level and per vessel)."""
    out = {k: v for k, v in doc.items() if k != SIMULATOR_KEY}
    vessels = out.get("vessel")
    if isinstance(vessels, list):
        out["vessel"] = [
            {k: v for k, v in t.items() if k != SIMULATOR_KEY} if isinstance(t, dict) else t
            for t in vessels
        ]
    return out


def parse_scenario(doc: dict[str, Any], source: str = "") -> Scenario:
    """Validate a parsed TOML document's companion-side sections into a ``Scenario``."""
    scenario = validate(Scenario, without_simulator(doc))
    _check_fleet(scenario)
    return scenario.model_copy(update={"source": source}) if source else scenario


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file's companion-side sections."""
    return parse_scenario(read_toml(path), source=str(path))
