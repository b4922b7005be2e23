"""3-DOF underactuated surface vessel: the paper's truth model, eqs. (1)-(2).

    q' = R(psi) nu                                   (1)
    nu' = h(u, v, r) + d + [tau_u/m11, -m23 tau_r/Delta, m22 tau_r/Delta]   (2)

with h the Coriolis and damping terms written out in the paper (the X, Y, N derivatives of
``sitl.dynamics.hull``). Only surge force and yaw moment are actuated. State rows are
(x_m, y_m, psi_rad, u_mps, v_mps, r_radps) in the NED fleet frame.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from sitl.dynamics.hull import HullParams, MassTerms
from usvlink._jit import jitable

#: Columns of a hull table and a mass table (one row per vessel).
HULL_FIELDS = len(HullParams._fields)
MASS_FIELDS = len(MassTerms._fields)

#: Kinds of vessel in a fleet model.
KIND_HULL = 0  # dynamics (2) driven by surge force and yaw moment
KIND_SCHEDULE = 1  # kinematic: body velocities prescribed by a schedule (the global leader)
KIND_VELOCITY = 2  # kinematic: surge speed and yaw rate held in ``commands`` (a leader in AUTO
# on waypoints: its autopilot's guidance sets them)


@jitable
def damping_terms(
    hull: HullParams, u: float, v: float, r: float
) -> tuple[float, float, float, float, float]:
    """kappa_11, kappa_22, kappa_23, kappa_32, kappa_33 of eq. (2) at (u, v, r)."""
    au = abs(u)
    av = abs(v)
    ar = abs(r)
    k11 = -(hull.X_u + hull.X_absu_u * au)
    k22 = -(hull.Y_v + hull.Y_absv_v * av + hull.Y_absr_v * ar)
    k23 = -(hull.Y_r + hull.Y_absv_r * av + hull.Y_absr_r * ar)
    k32 = -(hull.N_v + hull.N_absv_v * av + hull.N_absr_v * ar)
    k33 = -(hull.N_r + hull.N_absv_r * av + hull.N_absr_r * ar)
    return k11, k22, k23, k32, k33


@jitable
def body_acceleration(
    hull: HullParams,
    m: MassTerms,
    u: float,
    v: float,
    r: float,
    surge_force_n: float,
    yaw_moment_nm: float,
) -> tuple[float, float, float]:
    """(u', v', r') of eq. (2) without disturbance."""
    k11, k22, k23, k32, k33 = damping_terms(hull, u, v, r)
    h1 = (m.m22 * v * r + m.mt * r * r - k11 * u) / m.m11
    h2 = (
        (m.m22 * m.m23 - m.m11 * m.m23) * u * v
        + (m.m23 * m.mt - m.m11 * m.m33) * u * r
        + (k33 * r + k32 * v) * m.m23
        - (k23 * r + k22 * v) * m.m33
    ) / m.delta
    h3 = (
        (m.m11 * m.m22 - m.m22 * m.m22) * u * v
        + (m.m11 * m.m32 - m.mt * m.m22) * u * r
        - (k33 * r + k32 * v) * m.m22
        + (k23 * r + k22 * v) * m.m32
    ) / m.delta
    return (
        h1 + surge_force_n / m.m11,
        h2 - m.m23 * yaw_moment_nm / m.delta,
        h3 + m.m22 * yaw_moment_nm / m.delta,
    )


@jitable
def fleet_rates(psi: float, u: float, v: float, r: float) -> tuple[float, float, float]:
    """(x', y', psi') = R(psi) (u, v, r): eq. (1)."""
    c = math.cos(psi)
    s = math.sin(psi)
    return c * u - s * v, s * u + c * v, r


def hull_table(hulls: list[HullParams]) -> npt.NDArray[np.float64]:
    """Hull parameters as array rows: a compiled kernel unboxes an array far faster than a
    tuple of named tuples, which matters when the loop calling it runs in Python."""
    return np.array([tuple(h) for h in hulls], dtype=np.float64).reshape(len(hulls), HULL_FIELDS)


def mass_table(masses: list[MassTerms]) -> npt.NDArray[np.float64]:
    return np.array([tuple(m) for m in masses], dtype=np.float64).reshape(len(masses), MASS_FIELDS)


@jitable
def hull_of(table: npt.NDArray[np.float64], i: int) -> HullParams:
    r = table[i]
    return HullParams(
        r[0],
        r[1],
        r[2],
        r[3],
        r[4],
        r[5],
        r[6],
        r[7],
        r[8],
        r[9],
        r[10],
        r[11],
        r[12],
        r[13],
        r[14],
        r[15],
        r[16],
        r[17],
        r[18],
        r[19],
        r[20],
        r[21],
        r[22],
    )


@jitable
def masses_of(table: npt.NDArray[np.float64], i: int) -> MassTerms:
    r = table[i]
    return MassTerms(r[0], r[1], r[2], r[3], r[4], r[5], r[6])


class FleetModel(NamedTuple):
    """Everything the fleet derivative needs besides time and state.

    ``commands`` (n, 2) holds the applied (saturated) surge force and yaw moment, zero-order held
    over a physics step; the caller writes it between steps.
    """

    kinds: npt.NDArray[np.int64]  # (n,) KIND_HULL or KIND_SCHEDULE
    hulls: npt.NDArray[np.float64]  # (n, HULL_FIELDS) rows of HullParams fields, see hull_of
    masses: npt.NDArray[np.float64]  # (n, MASS_FIELDS) rows of MassTerms fields
    commands: npt.NDArray[np.float64]  # (n, 2): tau_u [N], tau_r [N m]
    schedule: npt.NDArray[np.float64]  # (k, 6) leader schedule rows, see leader.py
    schedule_start_s: npt.NDArray[np.float64]  # (n,) when each vessel's schedule began
    disturbance_constant: npt.NDArray[np.float64]  # (n, 3) [m/s^2, m/s^2, rad/s^2]
    disturbance_amplitude: npt.NDArray[np.float64]  # (n, 3)
    disturbance_omega_radps: npt.NDArray[np.float64]  # (n, 3)
    disturbance_phase_rad: npt.NDArray[np.float64]  # (n, 3)
    walk: npt.NDArray[np.float64]  # (n, K, 3) seeded random walk samples
    walk_dt_s: float
