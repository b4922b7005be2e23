"""A leader's state brought over its age lands where a constant-velocity leader really is; a
follower's own state brought over its actuation delay lands where its hull really is."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from sitl.dynamics.hull import CYBERSHIP2_2005, mass_terms
from sitl.dynamics.vessel import body_acceleration
from usvlink.control.formation import VesselPose
from usvlink.control.prediction import predict_own, predict_own_over, predict_pose

HULL = CYBERSHIP2_2005
MASS = mass_terms(HULL)
ZETA = MASS.m23 / MASS.m22


def exact(pose: VesselPose, age_s: float, steps: int = 20000) -> tuple[float, float, float]:
    """The kinematics dx/dt = R(psi) [u, v], dpsi/dt = r integrated finely (RK4)."""
    n, e, psi = pose.north_m, pose.east_m, pose.psi_rad
    h = age_s / steps

    def f(p: float) -> tuple[float, float]:
        return (
            pose.u_mps * math.cos(p) - pose.v_mps * math.sin(p),
            pose.u_mps * math.sin(p) + pose.v_mps * math.cos(p),
        )

    for _ in range(steps):
        k1 = f(psi)
        k2 = f(psi + 0.5 * h * pose.r_radps)
        k4 = f(psi + h * pose.r_radps)
        n += h * (k1[0] + 4 * k2[0] + k4[0]) / 6
        e += h * (k1[1] + 4 * k2[1] + k4[1]) / 6
        psi += h * pose.r_radps
    return n, e, psi


def test_a_straight_run() -> None:
    p = VesselPose(10.0, -3.0, math.radians(30), 0.2, 0.05, 0.0)
    q = predict_pose(p, 0.25)
    n, e, _ = exact(p, 0.25)
    assert q.north_m == pytest.approx(n, abs=1e-9)
    assert q.east_m == pytest.approx(e, abs=1e-9)
    assert q.psi_rad == p.psi_rad


@given(
    psi=st.floats(-math.pi, math.pi),
    u=st.floats(-2.0, 2.0),
    v=st.floats(-0.5, 0.5),
    r=st.floats(-1.0, 1.0),
    age=st.floats(-0.1, 1.0),
)
def test_a_constant_turn_over_any_age(psi: float, u: float, v: float, r: float, age: float) -> None:
    p = VesselPose(0.0, 0.0, psi, u, v, r)
    q = predict_pose(p, age)
    n, e, psi_end = exact(p, age, steps=400)
    # constant body velocities at a constant yaw rate trace a circle: the chord is exact
    assert math.hypot(q.north_m - n, q.east_m - e) < 1e-9 + 1e-9 * abs(age)
    assert math.isclose(math.cos(q.psi_rad), math.cos(psi_end), abs_tol=1e-9)
    assert math.isclose(math.sin(q.psi_rad), math.sin(psi_end), abs_tol=1e-9)


def test_no_age_no_change() -> None:
    p = VesselPose(1.0, 2.0, 0.3, 0.2, 0.0, 0.1)
    assert predict_pose(p, 0.0) == p


def hull_truth(
    pose: VesselPose, tau_u: float, tau_r: float, span_s: float, steps: int = 2000
) -> VesselPose:
    """The hull's eq. (2), damping and Coriolis terms included, integrated finely (RK4) under
    a held command."""

    def f(s: tuple[float, ...]) -> tuple[float, ...]:
        _, _, psi, u, v, r = s
        du, dv, dr = body_acceleration(HULL, MASS, u, v, r, tau_u, tau_r)
        c, sn = math.cos(psi), math.sin(psi)
        return (u * c - v * sn, u * sn + v * c, r, du, dv, dr)

    s = tuple(pose)
    h = span_s / steps
    for _ in range(steps):
        k1 = f(s)
        k2 = f(tuple(a + 0.5 * h * b for a, b in zip(s, k1, strict=True)))
        k3 = f(tuple(a + 0.5 * h * b for a, b in zip(s, k2, strict=True)))
        k4 = f(tuple(a + h * b for a, b in zip(s, k3, strict=True)))
        s = tuple(
            a + h / 6 * (b + 2 * c + 2 * d + e)
            for a, b, c, d, e in zip(s, k1, k2, k3, k4, strict=True)
        )
    return VesselPose(*s)


@pytest.mark.parametrize("span_s", [0.005, 0.01, 0.02])
@pytest.mark.parametrize("command", [(100.0, 20.0), (-428.0, 428.0), (3.0, -0.5)])
def test_the_own_state_brought_over_a_delay_lands_where_the_hull_is(
    span_s: float, command: tuple[float, float]
) -> None:
    """1-4 samples at 200 Hz under a held command, against the hull's full dynamics: what the
    prediction leaves out (damping, Coriolis, m33 for the yaw's effective inertia m33 -
    m23^2 / m22) stays below 8 % of what the command changes (6.4 % of the sway's change at
    the eps saturation's 428 N m held 20 ms, the yaw rate from 0.05 to 0.83 rad/s), or 2e-4
    m/s where a small command changes little (the damping of 0.2 N at 0.2 m/s)."""
    p = VesselPose(3.0, -2.0, 0.4, 0.2, 0.01, 0.05)
    tau_u, tau_r = command
    q = predict_own(p, tau_u, tau_r, MASS.m11, MASS.m33, ZETA, span_s)
    t = hull_truth(p, tau_u, tau_r, span_s)
    held = predict_pose(p, span_s)  # the state as the paper's law would take it: not moved on
    for got, true, stale in (
        (q.u_mps, t.u_mps, held.u_mps),
        (q.v_mps, t.v_mps, held.v_mps),
        (q.r_radps, t.r_radps, held.r_radps),
        (q.psi_rad, t.psi_rad, held.psi_rad),
    ):
        assert abs(got - true) <= 0.08 * abs(true - stale) + 2e-4
    assert math.hypot(q.north_m - t.north_m, q.east_m - t.east_m) < 1e-4


def test_no_inertia_keeps_the_velocities_and_no_delay_changes_nothing() -> None:
    p = VesselPose(1.0, 2.0, 0.3, 0.2, 0.0, 0.1)
    assert predict_own(p, 100.0, 10.0, MASS.m11, MASS.m33, ZETA, 0.0) == p
    q = predict_own(p, 100.0, 10.0, 0.0, 0.0, ZETA, 0.01)
    assert tuple(q) == pytest.approx(tuple(predict_pose(p, 0.01)), abs=1e-15)


def test_the_commands_in_flight_act_each_from_its_own_instant() -> None:
    """Sampled at 1.000 s, brought 12 ms ahead: the command acting at the sample (from 0.990),
    then one from 1.004 and one from 1.009; one acting from after the interval plays no part."""
    p = VesselPose(0.0, 0.0, 0.0, 0.2, 0.0, 0.0)
    acting = [(0.990, 50.0, -5.0), (1.004, 200.0, 30.0), (1.009, -100.0, 0.0), (1.02, 9e9, 9e9)]
    got = predict_own_over(p, 1.0, 0.012, acting, MASS.m11, MASS.m33, ZETA)
    want = predict_own(p, 50.0, -5.0, MASS.m11, MASS.m33, ZETA, 0.004)
    want = predict_own(want, 200.0, 30.0, MASS.m11, MASS.m33, ZETA, 0.005)
    want = predict_own(want, -100.0, 0.0, MASS.m11, MASS.m33, ZETA, 0.003)
    assert tuple(got) == pytest.approx(tuple(want), abs=1e-12)
    assert got.u_mps == pytest.approx(0.2 + (50 * 0.004 + 200 * 0.005 - 100 * 0.003) / MASS.m11)
    # before any command: no thrust, the velocities held
    none = predict_own_over(p, 1.0, 0.012, [], MASS.m11, MASS.m33, ZETA)
    assert tuple(none) == pytest.approx(tuple(predict_pose(p, 0.012)), abs=1e-15)
