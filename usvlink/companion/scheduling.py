"""Lockstep: a companion scheduled as a batch process (Linux ``SCHED_BATCH``, sched(7)).

In lockstep the simulator's step is the serial part of every sample: it sends each vessel its
ODOMETRY, then the radio's deliveries and its clock, and only then waits. Every datagram it
sends wakes a companion. A normal (``SCHED_OTHER``) process woken on a busy core may preempt
the one running there, so on a machine with fewer cores than processes the simulator was
preempted in the middle of its step by the companions it had just woken, and the others waited
for their telemetry meanwhile. A ``SCHED_BATCH`` process does not preempt on wake-up: it runs
once a core is free, which in lockstep is when the simulator has sent everything and waits.
On the 2-core development machine the simulator's ``sendto`` took 49 us with normal
companions and 15 us with batch ones, and a 50 Hz sample 13 % less wall time (docs/fleet.md).

Only a lockstep companion does this: one paced by the wall clock wants its wake-ups at once.
The policy is per thread in Linux and inherited by the threads a thread starts: it is set on
every thread there is (an import may have started one), before Zenoh starts its own.
"""

from __future__ import annotations

import contextlib
import logging
import os
from pathlib import Path

log = logging.getLogger(__name__)


def _threads() -> list[int]:
    try:
        return [int(t.name) for t in Path("/proc/self/task").iterdir()]
    except OSError:
        return [0]  # the calling thread


def batch_scheduling() -> bool:
    """Every thread of this process, and every thread they start from now on, as
    ``SCHED_BATCH`` (priority 0, allowed without privileges); false where the platform has no
    such policy or refuses it."""
    policy = getattr(os, "SCHED_BATCH", None)
    if policy is None or not hasattr(os, "sched_setscheduler"):
        return False
    try:
        os.sched_setscheduler(0, policy, os.sched_param(0))
    except OSError as exc:  # a sandbox that forbids it: lockstep still works, slower
        log.info("SCHED_BATCH refused (%s): the companion stays SCHED_OTHER", exc)
        return False
    for tid in _threads():
        with contextlib.suppress(OSError):  # a thread that has just ended
            os.sched_setscheduler(tid, policy, os.sched_param(0))
    return True
