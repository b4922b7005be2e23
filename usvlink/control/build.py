"""From a validated scenario to controller parameters, and the paper's funnel conditions."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from usvlink.control.formation import (
    FollowerParams,
    VesselPose,
    follower_step,
    initial_state,
)
from usvlink.control.geometry import final_funnel_offset_m
from usvlink.errors import ScenarioError
from usvlink.hull import control_point_offset_m

if TYPE_CHECKING:
    from usvlink.scenario import Pose, Scenario, VesselConfig


def avoid_radius_m(scenario: Scenario, vessel: VesselConfig) -> float:
    """R_i,b = l_a + R_m + gamma_b (Theorem 1(2)); l_a by the scenario's chosen reading."""
    f = vessel.follower
    assert f is not None
    l_a = final_funnel_offset_m(
        f.desired_distance_m,
        f.funnels.upper.final,
        f.funnels.lower.final,
        f.funnels.bearing.final,
        scenario.controller.avoid_radius_reading == "conservative",
    )
    return l_a + f.min_separation_m + f.gains.gamma_b_m


def follower_params(scenario: Scenario, vessel_id: int) -> FollowerParams:
    """The controller parameters of one follower."""
    vessel = scenario.vessel(vessel_id)
    f = vessel.follower
    if f is None:
        raise ValueError(f"vessel {vessel_id} is not a follower")
    leader = scenario.vessel(f.leader_id)
    g = f.gains
    fs = f.funnels
    return FollowerParams(
        desired_distance_m=f.desired_distance_m,
        desired_bearing_rad=f.desired_bearing_rad,
        k_distance=g.k_distance,
        k_bearing=g.k_bearing,
        k_heading=g.k_heading,
        k_surge=g.k_surge,
        k_sway=g.k_sway,
        k_yaw_rate=g.k_yaw_rate,
        eta_decay_per_s=g.eta_decay_per_s,
        gamma_theta_s=g.gamma_theta_s,
        gamma_psi_s=g.gamma_psi_s,
        gamma_o1_m=g.gamma_o1_m,
        gamma_o2_rad=g.gamma_o2_rad,
        gamma_a=g.gamma_a,
        avoid_radius_m=avoid_radius_m(scenario, vessel),
        avoidance_enabled=f.avoidance,
        funnel_upper=fs.upper,
        funnel_lower=fs.lower,
        funnel_bearing=fs.bearing,
        funnel_heading=fs.heading,
        funnel_surge=fs.surge,
        funnel_sway=fs.sway,
        funnel_yaw_rate=fs.yaw_rate,
        zeta_m=control_point_offset_m(vessel.hull),
        leader_zeta_m=control_point_offset_m(leader.hull),
        z_limit=scenario.controller.z_limit,
    )


def pose_of(p: Pose) -> VesselPose:
    return VesselPose(p.x_m, p.y_m, p.psi_rad, p.u_mps, p.v_mps, p.r_radps)


def obstacle_table(scenario: Scenario) -> npt.NDArray[np.float64]:
    """Rows (north_m, east_m, radius_m) of every obstacle in the scenario."""
    table = np.zeros((len(scenario.obstacles), 3))
    for k, ob in enumerate(scenario.obstacles):
        table[k] = (ob.x_m, ob.y_m, ob.radius_m)
    return table


_FUNNEL_NAMES = ("upper/lower", "bearing", "heading", "surge", "sway", "yaw_rate")


def funnel_condition_violations(scenario: Scenario) -> list[tuple[str, str]]:
    """Every (key, reason) where the scenario breaks the paper's conditions (21)-(22) at t0."""
    problems: list[tuple[str, str]] = []
    obstacles = obstacle_table(scenario)
    for k, vessel in enumerate(scenario.vessels):
        f = vessel.follower
        if f is None:
            continue
        key = f"vessel[{k}].funnels"
        if f.funnels.upper.initial > f.comm_range_m - f.desired_distance_m + 1e-12:
            problems.append(
                (
                    f"{key}.upper.initial",
                    f"condition (21): rhoU(0) = {f.funnels.upper.initial:g} exceeds "
                    f"L - l_r = {f.comm_range_m - f.desired_distance_m:g}",
                )
            )
        if f.funnels.lower.initial > f.desired_distance_m - f.min_separation_m + 1e-12:
            problems.append(
                (
                    f"{key}.lower.initial",
                    f"condition (21): rhoL(0) = {f.funnels.lower.initial:g} exceeds "
                    f"l_r - R_m = {f.desired_distance_m - f.min_separation_m:g}",
                )
            )
        leader = scenario.vessel(f.leader_id)
        _, out = follower_step(
            follower_params(scenario, vessel.id),
            initial_state(),
            pose_of(vessel.initial),
            pose_of(leader.initial),
            obstacles,
            0.0,
        )
        for n, z in enumerate(out.z):
            if not abs(z) < 1.0:
                what = "(21)" if n < 2 else "(22)"
                problems.append(
                    (
                        f"{key}.{_FUNNEL_NAMES[n].split('/')[0]}.initial",
                        f"condition {what}: the initial error e{n + 1} = {out.errors[n]:.4g} "
                        "lies outside its funnel at t0",
                    )
                )
        if not math.isfinite(out.distance_m):
            problems.append((f"vessel[{k}].initial", "vessel coincides with its leader"))
    return problems


def check_funnel_conditions(scenario: Scenario) -> None:
    """Refuse a scenario that breaks (21)-(22) unless it marks the violation as deliberate."""
    problems = funnel_condition_violations(scenario)
    if problems and not scenario.allow_funnel_condition_violation:
        key, reason = problems[0]
        raise ScenarioError(
            key,
            f"{reason}; set checks.allow_funnel_condition_violation = true for a deliberate "
            "violation (as the paper's Case 1 does)",
        )
