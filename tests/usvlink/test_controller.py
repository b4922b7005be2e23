"""The formation controller as a pure function: eta, filters, funnels, breaches, determinism."""

from __future__ import annotations

import math

import numpy as np
import pytest

from usvlink.control.build import follower_params
from usvlink.control.formation import (
    ControllerState,
    ControlOutput,
    FollowerParams,
    VesselPose,
    authority_limited,
    follower_step,
    initial_state,
    no_obstacles,
)
from usvlink.control.funnel import Funnel, funnel_value
from usvlink.scenario import Scenario, load_scenario


@pytest.fixture(scope="module")
def case2(case2_path: object) -> Scenario:
    return load_scenario(case2_path)  # type: ignore[arg-type]


@pytest.fixture(scope="module")
def params(case2: Scenario) -> FollowerParams:
    return follower_params(case2, 1)


LEADER = VesselPose(0.0, 0.0, 0.0, 0.2, 0.0, 0.0)
FOLLOWER = VesselPose(0.0, -5.0, 0.0, 0.0, 0.0, 0.0)


def run(
    p: FollowerParams, own: VesselPose, leader: VesselPose, t_end: float, dt: float
) -> tuple[ControllerState, ControlOutput]:
    state = initial_state()
    out = None
    for k in range(round(t_end / dt) + 1):
        state, out = follower_step(p, state, own, leader, no_obstacles(), k * dt)
    assert out is not None
    return state, out


def test_paper_eta_escapes_where_s_stays_finite(params: FollowerParams) -> None:
    """Eq. (28) blows up in finite time once k5 eps5 > lambda; s = tanh(eta) does not."""
    k5, lam, eps5 = params.k_sway, params.eta_decay_per_s, 1.0
    eta, t, dt = 0.0, 0.0, 1e-5
    with np.errstate(over="ignore", invalid="ignore"):
        while t < 1.0 and np.isfinite(eta):
            eta = eta + dt * (k5 * eps5 * np.cosh(eta) ** 2 - lam * np.sinh(eta) * np.cosh(eta))
            t += dt
    assert not np.isfinite(eta), "the paper's eta should escape within 1 s"

    # The controller under a persistent sway error: eps5 pinned at its saturation for 10 s.
    drifting = FOLLOWER._replace(v_mps=500.0)
    state, out = run(params, drifting, LEADER, 10.0, 0.005)
    assert out.eps[4] > 20.0  # z5 saturated: the condition that makes eta escape
    assert state.s_eta == 1.0
    assert all(math.isfinite(v) for v in (out.surge_force_n, out.yaw_moment_nm, out.s_eta))


def test_step_is_pure_and_deterministic(params: FollowerParams) -> None:
    s0 = initial_state()
    s1, o1 = follower_step(params, s0, FOLLOWER, LEADER, no_obstacles(), 0.0)
    s1b, o1b = follower_step(params, s0, FOLLOWER, LEADER, no_obstacles(), 0.0)
    assert s0 == initial_state()
    assert (s1, o1) == (s1b, o1b)
    s2, _ = follower_step(params, s1, FOLLOWER, LEADER, no_obstacles(), 0.005)
    s2b, _ = follower_step(params, s1, FOLLOWER, LEADER, no_obstacles(), 0.005)
    assert s2 == s2b
    assert s2.samples == 2


def test_first_sample_initialises_filters_to_their_inputs(params: FollowerParams) -> None:
    state, out = follower_step(params, initial_state(), FOLLOWER, LEADER, no_obstacles(), 12.5)
    assert state.t0_s == 12.5
    assert out.target_bearing_filtered_rad == out.target_bearing_rad == params.desired_bearing_rad
    assert out.approach_filtered_rad == out.approach_rad
    assert out.s_eta == 0.0
    # funnels start at their initial values at t0, whatever the clock reads
    assert out.bounds[0] == params.funnel_upper.initial


def test_filter_is_exact_for_any_sample_interval(params: FollowerParams) -> None:
    """After a step change of the approach angle, psi-bar decays as exp(-t / gamma_psi)."""
    moved = FOLLOWER._replace(north_m=-3.0, east_m=-3.0)
    results = []
    for dt in (0.001, 0.05):
        state, _ = follower_step(params, initial_state(), FOLLOWER, LEADER, no_obstacles(), 0.0)
        start = state.approach_filtered_rad
        for k in range(1, round(0.5 / dt) + 1):
            state, out = follower_step(params, state, moved, LEADER, no_obstacles(), k * dt)
        results.append(state.approach_filtered_rad)
        target = out.approach_rad
    expected = target + (start - target) * math.exp(-0.5 / params.gamma_psi_s)
    assert results[0] == pytest.approx(expected, abs=1e-9)
    assert results[1] == pytest.approx(expected, abs=1e-9)
    assert abs(start - target) > 0.1


def test_breaches_are_counted_per_error(params: FollowerParams) -> None:
    fast = FOLLOWER._replace(u_mps=50.0)  # e4 = u - u_v far outside rho4(0) = 10
    state, out = follower_step(params, initial_state(), fast, LEADER, no_obstacles(), 0.0)
    assert out.outside & 8
    assert state.breaches[3] == 1
    assert abs(out.z[3]) > 1.0  # z reported before saturation
    assert math.isfinite(out.eps[3])
    state, _ = follower_step(params, state, fast, LEADER, no_obstacles(), 0.005)
    assert state.breaches[3] == 2
    assert state.breaches[0] == 0


def test_funnel_shape() -> None:
    f = Funnel(2.2, 0.1, 0.2)
    assert funnel_value(f, 0.0) == pytest.approx(2.2)
    assert funnel_value(f, 1e3) == pytest.approx(0.1)
    assert funnel_value(f, 5.0) == pytest.approx(2.1 * math.exp(-1.0) + 0.1)


def test_virtual_controls_drive_distance_and_bearing_errors_down(params: FollowerParams) -> None:
    """The references satisfy l' = -k1 eps1 and l theta' = -k2 eps2 (eqs. 23-24 into eq. 4)."""
    _, out = follower_step(params, initial_state(), FOLLOWER, LEADER, no_obstacles(), 0.0)
    psi_i, th = FOLLOWER.psi_rad, out.bearing_rad
    a = psi_i - th
    l_dot = -out.surge_ref_mps * math.cos(a) + out.sway_ref_mps * math.sin(a)
    l_th_dot = -out.surge_ref_mps * math.sin(a) - out.sway_ref_mps * math.cos(a)
    assert l_dot == pytest.approx(-params.k_distance * out.eps[0])
    assert l_th_dot == pytest.approx(-params.k_bearing * out.eps[1])
    assert out.eps[0] > 0.0  # follower 1 starts 1 m too far


def test_authority_limit_caps_at_the_dead_beat_command() -> None:
    """m |e| / T: 2.76 kg m^2 x 0.2 rad/s / 5 ms = 110.4 N m, whatever the funnel law asks."""
    assert authority_limited(-400.0, 2.76, 0.2, 0.005) == pytest.approx(-110.4)
    assert authority_limited(400.0, 2.76, -0.2, 0.005) == pytest.approx(110.4)
    assert authority_limited(50.0, 2.76, 0.2, 0.005) == 50.0  # below the cap: unchanged
    assert authority_limited(-400.0, 0.0, 0.2, 0.005) == -400.0  # inertia 0: the paper's law


def test_authority_limit_leaves_the_law_alone_near_the_funnel_centre(
    params: FollowerParams,
) -> None:
    """The paper's yaw-rate law is k6 * 2 atanh(z6); the cap m33 rho6 z6 / T lies above it for
    |z6| below about 0.8, so inside there the commands are the paper's, and beyond it they are
    the cap."""
    assert params.yaw_inertia_kgm2 > 0.0
    rho6 = params.funnel_yaw_rate.final
    for z, capped in ((0.3, False), (0.7, False), (0.85, True), (0.95, True)):
        e6 = z * rho6
        law = -params.k_yaw_rate * 2.0 * math.atanh(z)
        got = authority_limited(law, params.yaw_inertia_kgm2, e6, params.sample_period_s)
        cap = params.yaw_inertia_kgm2 * e6 / params.sample_period_s
        if capped:
            assert got == pytest.approx(-cap) and abs(law) > cap
        else:
            assert got == law
