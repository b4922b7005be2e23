"""Prescribed body velocities for a kinematic vessel (the paper's global leader).

A schedule is an array of rows (t_start_s, surge_mps, sway_mps, yaw_rate_radps,
yaw_rate_amplitude_radps, yaw_rate_omega_radps); the row in force at t is the last one with
t_start_s <= t, and gives r(t) = yaw_rate + amplitude sin(omega t) (t absolute).
The paper's leader: (0.2, 0, 0) for t < 20 s, (0.2, 0, -0.1 sin(pi t / 20)) until 60 s, then
(0.2, 0, 0).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from usvlink._jit import jitable

SCHEDULE_COLUMNS = 6


@jitable
def scheduled_velocity(schedule: npt.NDArray[np.float64], t_s: float) -> tuple[float, float, float]:
    """(u, v, r) of the schedule at time t (zero before the first row)."""
    row = -1
    for k in range(schedule.shape[0]):
        if schedule[k, 0] <= t_s:
            row = k
    if row < 0:
        return 0.0, 0.0, 0.0
    r = schedule[row, 3] + schedule[row, 4] * math.sin(schedule[row, 5] * t_s)
    return schedule[row, 1], schedule[row, 2], r
