"""The leader-follower formation controller of the paper, eqs. (6)-(28), with the corrections to the
published text listed in ``docs/controller.md``.

Pure: ``follower_step(params, state, own, leader, obstacles, t_s) -> (state, output)``. The state
is explicit and immutable, so a controller can be stepped, copied and tested. Time is passed in
(the autopilot's telemetry clock), never read. Sampled-data form: the filters and the auxiliary
signal s = tanh(eta) are advanced exactly over the interval since the previous call with their
inputs held (zero-order hold).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from usvlink._jit import jitable
from usvlink.control.angles import wrap
from usvlink.control.funnel import (
    Funnel,
    funnel_value,
    normalised_distance_error,
    transformed_error,
)
from usvlink.control.geometry import (
    approach_angle,
    avoidance_target_bearing,
    control_point,
    range_bearing,
)
from usvlink.numeric import clip_symmetric


class FollowerParams(NamedTuple):
    """Design parameters of one follower i with leader j (paper symbols in brackets)."""

    desired_distance_m: float  # l_ij,r
    desired_bearing_rad: float  # theta_ij,r (Earth frame, follower to leader)
    k_distance: float  # k_i,1
    k_bearing: float  # k_i,2
    k_heading: float  # k_i,3
    k_surge: float  # k_i,4
    k_sway: float  # k_i,5
    k_yaw_rate: float  # k_i,6
    eta_decay_per_s: float  # lambda_i
    gamma_theta_s: float  # gamma_ij,theta (target-bearing filter)
    gamma_psi_s: float  # gamma_ij,psi (approach-angle filter)
    gamma_o1_m: float  # gamma_ij,o1
    gamma_o2_rad: float  # gamma_ij,o2
    gamma_a: float  # gamma_ij,a
    avoid_radius_m: float  # R_i,b = l_a + R_m + gamma_b
    avoidance_enabled: bool  # False: theta_d = theta_r (the paper's Case 1)
    funnel_upper: Funnel  # rho^U_ij,1
    funnel_lower: Funnel  # rho^L_ij,1
    funnel_bearing: Funnel  # rho_ij,2
    funnel_heading: Funnel  # rho_ij,3
    funnel_surge: Funnel  # rho_i,4
    funnel_sway: Funnel  # rho_i,5
    funnel_yaw_rate: Funnel  # rho_i,6
    zeta_m: float  # own control-point offset m23/m22
    leader_zeta_m: float  # the leader's
    z_limit: float  # |z| saturation just inside 1
    # Sampled-data authority limit (0: off, the paper's law): the hull's surge mass m11 and yaw
    # inertia m33 (rigid body and added mass) and the hold T (the control period, or the
    # stream's longer interval: usvlink.control.sampling.StampWindow). A command is capped at
    # m |e| / T, what removes the velocity error in one held sample and no more.
    surge_inertia_kg: float
    yaw_inertia_kgm2: float
    sample_period_s: float


class VesselPose(NamedTuple):
    """Pose and body velocities of a vessel in the fleet frame (NED, yaw from north)."""

    north_m: float
    east_m: float
    psi_rad: float
    u_mps: float
    v_mps: float
    r_radps: float


class ControllerState(NamedTuple):
    """Everything the controller carries between samples."""

    started: bool
    t0_s: float  # start of the funnels
    t_prev_s: float
    target_bearing_filtered_rad: float  # theta-bar_ij,d
    approach_filtered_rad: float  # psi-bar_ij,a
    s_eta: float  # s = tanh(eta_i), integrated as s' = k5 eps5 - lambda s
    eps5_held: float
    breaches: tuple[int, int, int, int, int, int]  # samples with |z_n| >= 1, n = 1..6
    samples: int


class ControlOutput(NamedTuple):
    """Commands and diagnostics of one sample."""

    surge_force_n: float  # tau_i,u = -k4 eps4
    yaw_moment_nm: float  # tau_i,r = -k6 eps6
    distance_m: float  # l_ij between control points
    bearing_rad: float  # theta_ij
    target_bearing_rad: float  # theta_ij,d
    target_bearing_filtered_rad: float  # theta-bar_ij,d
    approach_rad: float  # psi_ij,a
    approach_filtered_rad: float  # psi-bar_ij,a
    obstacle_distance_m: float  # l_i,b to the nearest obstacle (inf if none)
    surge_ref_mps: float  # u_i,v
    sway_ref_mps: float  # v_i,v
    yaw_rate_ref_radps: float  # r_i,v
    s_eta: float
    errors: tuple[float, float, float, float, float, float]  # e1..e6
    z: tuple[float, float, float, float, float, float]  # normalised, before saturation
    eps: tuple[float, float, float, float, float, float]
    # (rhoU_1, rhoL_1, rho_2, rho_3, rho_4, rho_5, rho_6) at this sample
    bounds: tuple[float, float, float, float, float, float, float]
    outside: int  # bit n-1 set when |z_n| >= 1 at this sample


def initial_state() -> ControllerState:
    """A controller that has not seen a sample yet (its first sample starts the funnels)."""
    return ControllerState(False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, (0, 0, 0, 0, 0, 0), 0)


def no_obstacles() -> npt.NDArray[np.float64]:
    """An empty obstacle table (rows: north_m, east_m, radius_m)."""
    return np.zeros((0, 3))


@jitable
def _nearest_obstacle(
    xbar: float, ybar: float, obstacles: npt.NDArray[np.float64]
) -> tuple[float, float]:
    """Surface distance and bearing from the nearest obstacle to the control point."""
    best = math.inf
    best_bearing = 0.0
    for k in range(obstacles.shape[0]):
        centre_dist, bearing = range_bearing(obstacles[k, 0], obstacles[k, 1], xbar, ybar)
        d = centre_dist - obstacles[k, 2]
        if d < best:
            best = d
            best_bearing = bearing
    return best, best_bearing


@jitable
def authority_limited(command: float, inertia: float, error: float, period_s: float) -> float:
    """A force or moment capped at ``inertia * |error| / period_s``: the sampled-data limit.

    Held over a sample of length T, a command tau changes the velocity by about tau T / m. The
    funnel law's gain grows without bound as its error nears the funnel, so in sampled data it
    overshoots: near its final width the paper's yaw-rate law at 200 Hz corrects 0.74 of its error
    per sample at the funnel centre and several times it at z = 0.9, which turns one jump of its
    reference into a bang-bang limit cycle (docs/controller.md). Capped at the dead-beat command
    m |e| / T, no sample corrects more than its error; below the cap (|z| < 0.8 for the paper's
    yaw-rate law) the paper's law is unchanged. ``inertia`` 0 turns the limit off.
    """
    if inertia <= 0.0:
        return command
    return clip_symmetric(command, inertia * abs(error) / period_s)


@jitable
def follower_step(
    p: FollowerParams,
    state: ControllerState,
    own: VesselPose,
    leader: VesselPose,
    obstacles: npt.NDArray[np.float64],
    t_s: float,
) -> tuple[ControllerState, ControlOutput]:
    """One sample of the follower controller.

    ``own`` needs pose and body velocities; of ``leader`` only the pose is used. ``obstacles``
    holds rows (north_m, east_m, radius_m) of the detections the follower has. ``t_s`` is the
    telemetry time of the sample.
    """
    xb_i, yb_i = control_point(own.north_m, own.east_m, own.psi_rad, p.zeta_m)
    xb_j, yb_j = control_point(leader.north_m, leader.east_m, leader.psi_rad, p.leader_zeta_m)
    l, th = range_bearing(xb_i, yb_i, xb_j, yb_j)  # noqa: E741 - the paper's l_ij
    psi_j = leader.psi_rad

    # --- desired bearing to the leader: eqs. (6)-(8) ---
    l_ib, th_ib = _nearest_obstacle(xb_i, yb_i, obstacles)
    if p.avoidance_enabled and obstacles.shape[0] > 0:
        theta_d = avoidance_target_bearing(
            l,
            th,
            l_ib,
            th_ib,
            psi_j,
            p.desired_distance_m,
            p.desired_bearing_rad,
            p.avoid_radius_m,
            p.gamma_o1_m,
            p.gamma_o2_rad,
        )
    else:
        theta_d = p.desired_bearing_rad

    # --- filters, exact over the held interval ---
    if state.started:
        t0 = state.t0_s
        dt = t_s - state.t_prev_s
        if dt < 0.0:
            dt = 0.0
        a_th = 1.0 - math.exp(-dt / p.gamma_theta_s)
        theta_df = wrap(
            state.target_bearing_filtered_rad
            + a_th * wrap(theta_d - state.target_bearing_filtered_rad)
        )
        decay = math.exp(-p.eta_decay_per_s * dt)
        s = state.s_eta * decay + (p.k_sway * state.eps5_held / p.eta_decay_per_s) * (1.0 - decay)
        if s > 1.0:
            s = 1.0
        elif s < -1.0:
            s = -1.0
    else:
        t0 = t_s
        dt = 0.0
        theta_df = theta_d
        s = 0.0
    psi_a = approach_angle(l, th, theta_df, psi_j, p.desired_distance_m, p.gamma_a)
    if state.started:
        a_psi = 1.0 - math.exp(-dt / p.gamma_psi_s)
        psi_af = wrap(
            state.approach_filtered_rad + a_psi * wrap(psi_a - state.approach_filtered_rad)
        )
    else:
        psi_af = psi_a

    # --- funnels ---
    tau = t_s - t0
    rho_u = funnel_value(p.funnel_upper, tau)
    rho_l = funnel_value(p.funnel_lower, tau)
    rho2 = funnel_value(p.funnel_bearing, tau)
    rho3 = funnel_value(p.funnel_heading, tau)
    rho4 = funnel_value(p.funnel_surge, tau)
    rho5 = funnel_value(p.funnel_sway, tau)
    rho6 = funnel_value(p.funnel_yaw_rate, tau)

    # --- kinematic errors and virtual controls: eqs. (9)-(11), (23)-(25) ---
    e1 = l - p.desired_distance_m
    e2 = wrap(th - theta_df)
    e3 = wrap(own.psi_rad - psi_af)
    z1 = normalised_distance_error(e1, rho_u, rho_l)
    z2 = e2 / rho2
    z3 = e3 / rho3
    eps1 = transformed_error(clip_symmetric(z1, p.z_limit))
    eps2 = transformed_error(clip_symmetric(z2, p.z_limit))
    eps3 = transformed_error(clip_symmetric(z3, p.z_limit))
    c = math.cos(own.psi_rad - th)
    sn = math.sin(own.psi_rad - th)
    u_v = p.k_distance * eps1 * c + p.k_bearing * eps2 * sn
    v_v = -p.k_distance * eps1 * sn + p.k_bearing * eps2 * c
    r_v = -p.k_heading * eps3

    # --- velocity errors and control laws: eqs. (12)-(14), (26)-(28) ---
    vbar = own.v_mps + p.zeta_m * own.r_radps
    e4 = own.u_mps - u_v
    e5 = vbar - v_v - s
    e6 = own.r_radps - r_v
    z4 = e4 / rho4
    z5 = e5 / rho5
    z6 = e6 / rho6
    eps4 = transformed_error(clip_symmetric(z4, p.z_limit))
    eps5 = transformed_error(clip_symmetric(z5, p.z_limit))
    eps6 = transformed_error(clip_symmetric(z6, p.z_limit))
    tau_u = authority_limited(-p.k_surge * eps4, p.surge_inertia_kg, e4, p.sample_period_s)
    tau_r = authority_limited(-p.k_yaw_rate * eps6, p.yaw_inertia_kgm2, e6, p.sample_period_s)

    # --- funnel breaches ---
    outside = 0
    b = state.breaches
    b1, b2, b3, b4, b5, b6 = b[0], b[1], b[2], b[3], b[4], b[5]
    if abs(z1) >= 1.0:
        outside |= 1
        b1 += 1
    if abs(z2) >= 1.0:
        outside |= 2
        b2 += 1
    if abs(z3) >= 1.0:
        outside |= 4
        b3 += 1
    if abs(z4) >= 1.0:
        outside |= 8
        b4 += 1
    if abs(z5) >= 1.0:
        outside |= 16
        b5 += 1
    if abs(z6) >= 1.0:
        outside |= 32
        b6 += 1

    new_state = ControllerState(
        True, t0, t_s, theta_df, psi_af, s, eps5, (b1, b2, b3, b4, b5, b6), state.samples + 1
    )
    out = ControlOutput(
        tau_u,
        tau_r,
        l,
        th,
        theta_d,
        theta_df,
        psi_a,
        psi_af,
        l_ib,
        u_v,
        v_v,
        r_v,
        s,
        (e1, e2, e3, e4, e5, e6),
        (z1, z2, z3, z4, z5, z6),
        (eps1, eps2, eps3, eps4, eps5, eps6),
        (rho_u, rho_l, rho2, rho3, rho4, rho5, rho6),
        outside,
    )
    return new_state, out


#: Names of the flattened diagnostics of ``ControlOutput``, in ``write_output_row`` order.
DIAGNOSTIC_COLUMNS: tuple[str, ...] = (
    "tau_u_cmd_n",
    "tau_r_cmd_nm",
    "l_m",
    "theta_rad",
    "theta_d_rad",
    "theta_df_rad",
    "psi_a_rad",
    "psi_af_rad",
    "l_ob_m",
    "u_ref_mps",
    "v_ref_mps",
    "r_ref_radps",
    "s_eta",
    *(f"e{n}" for n in range(1, 7)),
    *(f"z{n}" for n in range(1, 7)),
    *(f"eps{n}" for n in range(1, 7)),
    "rho_upper_m",
    "rho_lower_m",
    *(f"rho{n}" for n in range(2, 7)),
    "outside_mask",
)


@jitable
def write_output_row(out: ControlOutput, row: npt.NDArray[np.float64]) -> None:
    """Flatten a ``ControlOutput`` into ``row`` (length ``len(DIAGNOSTIC_COLUMNS)``)."""
    row[0] = out.surge_force_n
    row[1] = out.yaw_moment_nm
    row[2] = out.distance_m
    row[3] = out.bearing_rad
    row[4] = out.target_bearing_rad
    row[5] = out.target_bearing_filtered_rad
    row[6] = out.approach_rad
    row[7] = out.approach_filtered_rad
    row[8] = out.obstacle_distance_m
    row[9] = out.surge_ref_mps
    row[10] = out.sway_ref_mps
    row[11] = out.yaw_rate_ref_radps
    row[12] = out.s_eta
    for n in range(6):
        row[13 + n] = out.errors[n]
        row[19 + n] = out.z[n]
        row[25 + n] = out.eps[n]
    for n in range(7):
        row[31 + n] = out.bounds[n]
    row[38] = out.outside
