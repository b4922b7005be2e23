"""A setpoint hysteresis band, pure: an experiment, reverted (docs/controller.md, "The
actuator's steps").

``hold_within`` keeps the last sent setpoint until the controller's command has moved a band's
width from it, meant to stop Rover's whole-percent throttle from toggling between two steps.
Measured on the paper's Case 2 it made the toggling worse, not better.
"""

from __future__ import annotations

from usvlink._jit import jitable


@jitable
def hold_within(sent: float, command: float, band: float) -> float:
    """``sent`` while ``command`` is less than ``band`` from it, else ``command``; full
    deflection and zero pass as they are. Fractions of full scale."""
    if abs(command - sent) < band and abs(command) < 1.0 and command != 0.0:
        return sent
    return command
