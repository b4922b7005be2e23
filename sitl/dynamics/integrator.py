"""Fixed-step classical Runge-Kutta, kept apart from every derivative it integrates."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import numpy.typing as npt

from usvlink._jit import jitable

Derivative = Callable[[float, npt.NDArray[np.float64], Any], npt.NDArray[np.float64]]


@jitable
def rk4_step(
    f: Derivative, t_s: float, x: npt.NDArray[np.float64], dt_s: float, model: Any
) -> npt.NDArray[np.float64]:
    """x(t + dt) by RK4 for x' = f(t, x, model); ``model`` holds inputs held over the step."""
    k1 = f(t_s, x, model)
    k2 = f(t_s + 0.5 * dt_s, x + (0.5 * dt_s) * k1, model)
    k3 = f(t_s + 0.5 * dt_s, x + (0.5 * dt_s) * k2, model)
    k4 = f(t_s + dt_s, x + dt_s * k3, model)
    return x + (dt_s / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
