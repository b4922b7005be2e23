"""A leader's state brought over its age lands where a constant-velocity leader really is."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from usvlink.control.formation import VesselPose
from usvlink.control.prediction import predict_pose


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
