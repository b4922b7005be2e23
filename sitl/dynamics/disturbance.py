"""Bounded external disturbances d_i of eq. (2), unknown to the controller.

Per vessel and per degree of freedom (surge m/s^2, sway m/s^2, yaw rad/s^2):
d(t) = constant + amplitude sin(omega t + phase) + w(t), where w is a seeded random walk
(increments N(0, sigma^2 dt), clipped to +-bound), sampled on a grid and interpolated linearly.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from usvlink._jit import jitable


def random_walk_table(
    sigma: npt.NDArray[np.float64],
    bound: npt.NDArray[np.float64],
    duration_s: float,
    dt_s: float,
    seed: int,
) -> npt.NDArray[np.float64]:
    """(n, K, 3) samples of clipped random walks, one per vessel and DOF, starting at zero.

    ``sigma`` and ``bound`` are (n, 3): the walk's intensity [unit/sqrt(s)] and its clip.
    """
    n = sigma.shape[0]
    steps = int(np.ceil(duration_s / dt_s)) + 2
    rng = np.random.default_rng(seed)
    table = np.zeros((n, steps, 3))
    increments = rng.standard_normal((n, steps - 1, 3)) * (sigma[:, None, :] * np.sqrt(dt_s))
    for k in range(1, steps):
        table[:, k, :] = np.clip(table[:, k - 1, :] + increments[:, k - 1, :], -bound, bound)
    return table


@jitable
def walk_value(walk: npt.NDArray[np.float64], dt_s: float, i: int, dof: int, t_s: float) -> float:
    """The random walk of vessel i, DOF dof, at time t (held at the ends of the table)."""
    k_max = walk.shape[1] - 1
    if k_max < 1:
        return 0.0
    pos = t_s / dt_s
    if pos <= 0.0:
        return walk[i, 0, dof]
    k = int(pos)
    if k >= k_max:
        return walk[i, k_max, dof]
    frac = pos - k
    return walk[i, k, dof] * (1.0 - frac) + walk[i, k + 1, dof] * frac
