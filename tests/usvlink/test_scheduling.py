"""A lockstep companion schedules itself SCHED_BATCH, every thread of it: those it had before
(an import may start one) and those it starts after (Zenoh's). In a process of its own, so the
test process keeps its policy."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest

pytestmark = pytest.mark.skipif(
    not hasattr(os, "SCHED_BATCH"), reason="no SCHED_BATCH on this platform (Linux only)"
)

SCRIPT = textwrap.dedent(
    """
    import os, threading
    from pathlib import Path
    from usvlink.companion.scheduling import batch_scheduling

    before = threading.Event()
    old = threading.Thread(target=before.wait, daemon=True)
    old.start()  # a thread that was there first
    assert os.sched_getscheduler(0) == os.SCHED_OTHER
    assert batch_scheduling()
    done = threading.Event()
    seen = []
    new = threading.Thread(target=lambda: (seen.append(os.sched_getscheduler(0)), done.wait()))
    new.start()  # one started after
    while not seen:
        pass
    policies = {
        int(t.name): os.sched_getscheduler(int(t.name))
        for t in Path("/proc/self/task").iterdir()
    }
    before.set()
    done.set()
    print(len(policies), all(p == os.SCHED_BATCH for p in policies.values()), seen)
    """
)


def test_every_thread_runs_as_a_batch_process() -> None:
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=60, check=True
    ).stdout.split(maxsplit=2)
    threads, all_batch, seen_by_new = int(out[0]), out[1], out[2].strip()
    assert threads >= 3  # main, the one before, the one after
    assert all_batch == "True"
    assert seen_by_new == f"[{os.SCHED_BATCH}]"
