"""The fleet's derivative: every vessel's eqs. (1)-(2) (or its kinematics), stacked."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from sitl.dynamics.disturbance import walk_value
from sitl.dynamics.integrator import rk4_step
from sitl.dynamics.leader import scheduled_velocity
from sitl.dynamics.vessel import (
    KIND_SCHEDULE,
    KIND_VELOCITY,
    FleetModel,
    body_acceleration,
    fleet_rates,
    hull_of,
    masses_of,
)
from usvlink._jit import jitable, kernel


@jitable
def disturbance(model: FleetModel, i: int, dof: int, t_s: float) -> float:
    """d_i,dof(t)."""
    return (
        model.disturbance_constant[i, dof]
        + model.disturbance_amplitude[i, dof]
        * math.sin(
            model.disturbance_omega_radps[i, dof] * t_s + model.disturbance_phase_rad[i, dof]
        )
        + walk_value(model.walk, model.walk_dt_s, i, dof, t_s)
    )


@jitable
def fleet_derivative(
    t_s: float, x: npt.NDArray[np.float64], model: FleetModel
) -> npt.NDArray[np.float64]:
    """x' for the (n, 6) fleet state at time t with the model's held commands."""
    n = x.shape[0]
    xdot = np.empty_like(x)
    for i in range(n):
        psi = x[i, 2]
        if model.kinds[i] == KIND_SCHEDULE:
            u, v, r = scheduled_velocity(model.schedule, t_s - model.schedule_start_s[i])
            du = 0.0
            dv = 0.0
            dr = 0.0
        elif model.kinds[i] == KIND_VELOCITY:
            u = model.commands[i, 0]
            v = 0.0
            r = model.commands[i, 1]
            du = 0.0
            dv = 0.0
            dr = 0.0
        else:
            u = x[i, 3]
            v = x[i, 4]
            r = x[i, 5]
            du, dv, dr = body_acceleration(
                hull_of(model.hulls, i),
                masses_of(model.masses, i),
                u,
                v,
                r,
                model.commands[i, 0],
                model.commands[i, 1],
            )
            du += disturbance(model, i, 0, t_s)
            dv += disturbance(model, i, 1, t_s)
            dr += disturbance(model, i, 2, t_s)
        dx, dy, dpsi = fleet_rates(psi, u, v, r)
        xdot[i, 0] = dx
        xdot[i, 1] = dy
        xdot[i, 2] = dpsi
        xdot[i, 3] = du
        xdot[i, 4] = dv
        xdot[i, 5] = dr
    return xdot


@jitable
def sync_scheduled_velocities(t_s: float, x: npt.NDArray[np.float64], model: FleetModel) -> None:
    """Write the schedule's (u, v, r), or the held (u, 0, r), into the state rows of kinematic
    vessels."""
    for i in range(x.shape[0]):
        if model.kinds[i] == KIND_SCHEDULE:
            u, v, r = scheduled_velocity(model.schedule, t_s - model.schedule_start_s[i])
            x[i, 3] = u
            x[i, 4] = v
            x[i, 5] = r
        elif model.kinds[i] == KIND_VELOCITY:
            x[i, 3] = model.commands[i, 0]
            x[i, 4] = 0.0
            x[i, 5] = model.commands[i, 1]


@jitable
def advance(
    t_s: float, x: npt.NDArray[np.float64], dt_s: float, steps: int, model: FleetModel
) -> npt.NDArray[np.float64]:
    """``steps`` RK4 steps of dt_s from t_s with the model's commands held."""
    for k in range(steps):
        x = rk4_step(fleet_derivative, t_s + k * dt_s, x, dt_s, model)
        sync_scheduled_velocities(t_s + (k + 1) * dt_s, x, model)
    return x


@kernel
def advance_compiled(
    t_s: float, x: npt.NDArray[np.float64], dt_s: float, steps: int, model: FleetModel
) -> npt.NDArray[np.float64]:
    """``advance`` as one compiled call, for loops that run in Python (the real-time sim)."""
    return advance(t_s, x, dt_s, steps, model)
