"""Angle helpers. Every angle difference in the controller goes through ``wrap``."""

from __future__ import annotations

import math

from usvlink._jit import jitable


@jitable
def wrap(angle_rad: float) -> float:
    """Wrap an angle to (-pi, pi]."""
    return angle_rad - 2.0 * math.pi * math.ceil((angle_rad - math.pi) / (2.0 * math.pi))
