"""Small numeric helpers shared by the controller and the simulator."""

from __future__ import annotations

from usvlink._jit import jitable


@jitable
def clip_symmetric(value: float, limit: float) -> float:
    """Clip to [-limit, limit]."""
    if value > limit:
        return limit
    if value < -limit:
        return -limit
    return value
