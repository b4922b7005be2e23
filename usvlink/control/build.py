"""From a validated scenario to one follower's controller parameters (FollowerParams)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from usvlink.control.formation import FollowerParams
from usvlink.control.funnel import Funnel
from usvlink.control.geometry import final_funnel_offset_m
from usvlink.control.sampling import outer_gain_scale

if TYPE_CHECKING:
    from usvlink.scenario import FollowerVessel, FunnelSpec, Scenario


def avoid_radius_m(scenario: Scenario, f: FollowerVessel) -> float:
    """R_i,b = l_a + R_m + gamma_b (Theorem 1(2)); l_a by the scenario's chosen reading."""
    l_a = final_funnel_offset_m(
        f.desired_distance_m,
        f.funnels.upper.final,
        f.funnels.lower.final,
        f.funnels.bearing.final,
        scenario.controller.avoid_radius_reading == "conservative",
    )
    return l_a + f.min_separation_m + f.gains.gamma_b_m


def _funnel(spec: FunnelSpec) -> Funnel:
    return Funnel(spec.initial, spec.final, spec.decay_per_s)


def follower_params(
    scenario: Scenario, vessel_id: int, hold_s: float | None = None
) -> FollowerParams:
    """The controller parameters of one follower (its outer gains k1-k3 scaled as
    ``controller.outer_gain_per_sample_max`` asks; unscaled when it is unset), for commands
    held ``hold_s`` (default the control period; longer when the telemetry comes slower or
    unevenly, ``usvlink.control.sampling.StampWindow.hold_s``): the authority limit's T, and
    the period the outer-gain cap is judged at."""
    f = scenario.vessel(vessel_id).follower
    if f is None:
        raise ValueError(f"vessel {vessel_id} is not a follower")
    leader = scenario.vessel(f.leader_id)
    g = f.gains
    fs = f.funnels
    period_s = 1.0 / scenario.controller.control_rate_hz if hold_s is None else hold_s
    s = outer_gain_scale(scenario, vessel_id, period_s)
    return FollowerParams(
        desired_distance_m=f.desired_distance_m,
        desired_bearing_rad=f.desired_bearing_rad,
        k_distance=s * g.k_distance,
        k_bearing=s * g.k_bearing,
        k_heading=s * g.k_heading,
        k_surge=g.k_surge,
        k_sway=g.k_sway,
        k_yaw_rate=g.k_yaw_rate,
        eta_decay_per_s=g.eta_decay_per_s,
        gamma_theta_s=g.gamma_theta_s,
        gamma_psi_s=g.gamma_psi_s,
        gamma_o1_m=g.gamma_o1_m,
        gamma_o2_rad=g.gamma_o2_rad,
        gamma_a=g.gamma_a,
        avoid_radius_m=avoid_radius_m(scenario, f),
        avoidance_enabled=f.avoidance,
        funnel_upper=_funnel(fs.upper),
        funnel_lower=_funnel(fs.lower),
        funnel_bearing=_funnel(fs.bearing),
        funnel_heading=_funnel(fs.heading),
        funnel_surge=_funnel(fs.surge),
        funnel_sway=_funnel(fs.sway),
        funnel_yaw_rate=_funnel(fs.yaw_rate),
        zeta_m=f.control_point_offset_m,
        leader_zeta_m=leader.control_point_offset_m,
        z_limit=scenario.controller.z_limit,
        surge_inertia_kg=f.surge_inertia_kg or 0.0,
        yaw_inertia_kgm2=f.yaw_inertia_kgm2 or 0.0,
        sample_period_s=period_s,
    )
