"""The fleet launcher's watch over its companion processes.

One ``Supervisor`` starts a ``usvlink control`` process per vessel, polls them, and records every
exit on the simulated clock: which vessel, when, with what code, and until when it was without
a companion (uncontrolled). A dead companion is restarted when the scenario says so. What it
recorded goes into ``summary.json`` (``companions``, ``uncontrolled``); a run in which a vessel
went uncontrolled says so there, whatever its distances did.
"""

from __future__ import annotations

import logging
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from usvlink.resources import Closing

log = logging.getLogger(__name__)

#: Children are polled at most this often (wall seconds).
POLL_PERIOD_S = 0.2
#: On stop, companions get this long after SIGINT to leave their vessels safe.
STOP_GRACE_S = 2.0


def companion_command(config: Path, vessel_id: int) -> list[str]:
    return [sys.executable, "-m", "usvlink", "control", str(config), "--vessel", str(vessel_id)]


@dataclass
class Exit:
    vessel_id: int
    at_s: float  # simulated time of the exit as the launcher saw it
    returncode: int
    until_s: float | None = None  # when a new companion was up again (None: never)


def tree_cpu_by_pid(pid: int) -> dict[int, float]:
    """CPU seconds (user and system, with its reaped children's) each living process of the
    tree rooted at ``pid`` has spent, by process id, from /proc; empty where there is no
    /proc or no such process."""
    ticks = os.sysconf("SC_CLK_TCK")
    children: dict[int, list[int]] = {}
    stats: dict[int, list[str]] = {}
    try:
        entries = [e for e in Path("/proc").iterdir() if e.name.isdigit()]
    except OSError:
        return {}
    for entry in entries:
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue  # gone meanwhile
        stats[int(entry.name)] = fields
        children.setdefault(int(fields[1]), []).append(int(entry.name))
    out: dict[int, float] = {}
    todo = [pid]
    while todo:
        p = todo.pop()
        row = stats.get(p)
        if row is None:
            continue
        out[p] = sum(int(x) for x in row[11:15]) / ticks  # utime stime cutime cstime
        todo += children.get(p, [])
    return out


def tree_cpu_s(pid: int) -> float:
    """CPU seconds process ``pid`` and every living descendant of it have spent (with their
    reaped children's), from /proc; 0 where there is no /proc."""
    return sum(tree_cpu_by_pid(pid).values())


@dataclass
class Child:
    vessel_id: int
    proc: subprocess.Popen[bytes]
    log: IO[bytes]
    starts: int = 1


@dataclass
class Supervisor(Closing):
    """Starts, watches and stops one companion process per vessel."""

    config: Path
    out: Path
    vessel_ids: list[int]
    restart: bool = False
    extra_args: dict[int, list[str]] = field(default_factory=dict)  # per vessel
    children: dict[int, Child] = field(default_factory=dict)
    exits: list[Exit] = field(default_factory=list)
    _next_poll: float = 0.0
    _stopping: bool = False

    def open(self) -> None:
        for vid in self.vessel_ids:
            self._start(vid)

    def _start(self, vid: int) -> None:
        log_path = self.out / f"companion-{vid}.log"
        logf = log_path.open("ab")
        proc = subprocess.Popen(
            [*companion_command(self.config, vid), *self.extra_args.get(vid, [])],
            stdout=logf,
            stderr=subprocess.STDOUT,
        )
        old = self.children.get(vid)
        if old is not None:
            old.log.close()
        self.children[vid] = Child(vid, proc, logf, (old.starts + 1) if old else 1)

    def dead(self) -> list[int]:
        """Vessels whose companion has exited and was not restarted."""
        return [vid for vid, c in self.children.items() if c.proc.poll() is not None]

    def _open_exit(self, vid: int) -> Exit | None:
        return next((e for e in self.exits if e.vessel_id == vid and e.until_s is None), None)

    def poll(self, t_s: float, alive: set[int]) -> None:
        """Note exits and returns at simulated time ``t_s``; ``alive``: liveliness tokens up."""
        now = time.monotonic()
        if self._stopping or now < self._next_poll:
            return
        self._next_poll = now + POLL_PERIOD_S
        for vid, child in list(self.children.items()):
            code = child.proc.poll()
            pending = self._open_exit(vid)
            if code is not None:
                if pending is None:
                    log.warning(
                        "vessel %d: companion exited (code %d) at t = %.2f s", vid, code, t_s
                    )
                    self.exits.append(Exit(vid, t_s, code))
                if self.restart:
                    log.warning("vessel %d: restarting its companion", vid)
                    self._start(vid)
            elif pending is not None and vid in alive:
                pending.until_s = t_s
                log.warning("vessel %d: companion back at t = %.2f s", vid, t_s)

    def report(self, shift_s: float = 0.0) -> dict[str, Any]:
        """For summary.json: exits and uncontrolled spans, times shifted by ``-shift_s``."""
        return {
            "companions": {
                str(vid): {
                    "starts": c.starts,
                    "exits": [
                        {"t_s": e.at_s - shift_s, "returncode": e.returncode}
                        for e in self.exits
                        if e.vessel_id == vid
                    ],
                }
                for vid, c in sorted(self.children.items())
            },
            "uncontrolled": [
                {
                    "vessel": e.vessel_id,
                    "from_s": e.at_s - shift_s,
                    "to_s": None if e.until_s is None else e.until_s - shift_s,
                }
                for e in self.exits
            ],
        }

    def close(self) -> None:
        """SIGINT to every companion (they leave their vessels safe), then wait, then kill."""
        self._stopping = True
        for c in self.children.values():
            if c.proc.poll() is None:
                c.proc.send_signal(signal.SIGINT)
        deadline = time.monotonic() + STOP_GRACE_S
        for c in self.children.values():
            try:
                c.proc.wait(timeout=max(deadline - time.monotonic(), 0.05))
            except subprocess.TimeoutExpired:
                c.proc.kill()
                c.proc.wait()
            c.log.close()
