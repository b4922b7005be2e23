"""When ArduPilot Rover reads its RC input: pure, and compiled into the offline kernel, so the
offline loop acts on a setpoint from the instant the networked autopilot does.

An RC override (MANUAL_CONTROL, RC_CHANNELS_OVERRIDE) is stored when the message is handled
(``RC_Channel::set_override``), but the channels' readings that MANUAL drives the motors from
change only when ``Rover::read_radio`` runs ``RC_Channels::read_input``. That task is in
``Rover::scheduler_tasks`` at 50 Hz, first in the table: ``AP_Scheduler`` runs it every
``max(1, SCHED_LOOP_RATE // 50)`` main-loop ticks (every 20 ms at 400 Hz, every tick at 50 or
63 Hz), before the GCS task of the same tick handles what arrived. So a setpoint handled at t
acts from the first read after t (one handled on a read's instant waits for the next), and of
several handled between two reads only the last ever acts.

Without a receiver (the companion's case), ``read_input`` returns early unless a new override
came, and ``RC_Channel::update`` leaves a channel whose override was released or has expired
(``RC_OVERRIDE_TIME``) at its last reading: the last setpoint keeps driving until something
else stops it (a failsafe, a mode change). ``sitl.autopilot.vehicle`` keeps those readings.

Read in ArduPilot's ``Rover/Rover.cpp``, ``Rover/radio.cpp``,
``libraries/RC_Channel/RC_Channels.cpp`` and ``RC_Channel.cpp`` (master, 2026).
"""

from __future__ import annotations

import math

from sitl.clock import SAME_INSTANT_S
from usvlink._jit import jitable
from usvlink.mavlink.ardupilot import READ_RADIO_HZ

#: ``[sim.autopilot] rc_input``: read by ``Rover::read_radio`` (what every Rover does)
RC_INPUT_SCHEDULED = "scheduled"
#: ``[sim.autopilot] rc_input``: each override read as it is handled (an ideal autopilot,
#: not ArduPilot: the paper's loop, where a command acts at its sample)
RC_INPUT_ON_ARRIVAL = "on_arrival"
RC_INPUTS = (RC_INPUT_SCHEDULED, RC_INPUT_ON_ARRIVAL)


def read_radio_period_s(rc_input: str, loop_rate_hz: int) -> float:
    """The interval of ``Rover::read_radio`` on a main loop of ``loop_rate_hz``
    (``SCHED_LOOP_RATE``): ``AP_Scheduler`` runs a task every ``loop_rate // task_rate`` ticks,
    at least every tick, of ``1000000 // loop_rate`` us each. 0 for ``RC_INPUT_ON_ARRIVAL``,
    where each override is read as it is handled."""
    if rc_input not in RC_INPUTS:
        raise ValueError(f"rc_input: {rc_input!r} is none of {RC_INPUTS}")
    if rc_input == RC_INPUT_ON_ARRIVAL:
        return 0.0
    return scheduler_task_period_s(READ_RADIO_HZ, loop_rate_hz)


def scheduler_task_period_s(task_hz: int, loop_rate_hz: int) -> float:
    """The interval of a task of ``Rover::scheduler_tasks`` at ``task_hz`` on a main loop of
    ``loop_rate_hz``: ``AP_Scheduler`` runs it every ``loop_rate // task_hz`` ticks, at least
    every tick, of ``1000000 // loop_rate`` us each."""
    ticks = max(1, int(loop_rate_hz) // int(task_hz))
    return ticks * (1_000_000 // int(loop_rate_hz)) * 1e-6


@jitable
def read_radio_index(t_s: float, period_s: float, anchor_s: float) -> int:
    """The last read at or before ``t_s`` (reads at ``anchor_s + k period_s``, from boot)."""
    return math.floor((t_s - anchor_s + SAME_INSTANT_S) / period_s)


@jitable
def read_radio_step(handled_step: int, dt_s: float, period_s: float, anchor_s: float) -> int:
    """The physics step (of ``dt_s``, from t = 0) from which an override handled at step
    ``handled_step`` acts: the step at or after the first read after it. ``period_s`` 0: the
    step it was handled on (``RC_INPUT_ON_ARRIVAL``)."""
    if period_s <= 0.0:
        return handled_step
    k = read_radio_index(handled_step * dt_s, period_s, anchor_s) + 1
    read_s = anchor_s + k * period_s
    return math.ceil((read_s - SAME_INSTANT_S) / dt_s)  # as sitl.clock.steps_until
