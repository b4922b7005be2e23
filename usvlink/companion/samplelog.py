"""The companion's own record of its control samples: ``usvlink control --sample-log FILE``.

One CSV row per sample at which the follower's companion decided a setpoint, on the
autopilot's clock: the sample's ODOMETRY time, the stamp of the leader state it had (empty when
it had none), the command hold its authority limit assumed (s), the stamp of the obstacle
report it had (empty: none), how many of its detections it used (-1: none, the report
missing or too old) and how far ahead of the sample it brought its own state (s;
``[companion] predict_own``, 0 otherwise). Samples it never decided
on (a backlog it skipped, a stale or implausible sample, before arming) have no row. With the
autopilot's record of when each setpoint acted, this is the timing ``sitl offline --timing-from``
replays. Each process writes its own header row: a companion that restarted shows as a second
header in the same file. Each row reaches the file before its setpoint is sent, so a companion
killed by SIGKILL leaves every sample whose setpoint acted (line buffering: 1.8 us a row more
than a 64 KiB buffer on the development machine).
"""

from __future__ import annotations

from pathlib import Path
from typing import TextIO

from usvlink.resources import Closing

#: The header row (and the columns' order).
SAMPLE_LOG_COLUMNS = (
    "t_s",
    "leader_t_s",
    "hold_s",
    "obstacles_t_s",
    "obstacles_used",
    "ahead_s",
)


class SampleLog(Closing):
    """Appends one row per control sample to a CSV file, a write per row."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._file: TextIO | None = None
        self.rows = 0

    def open(self) -> None:
        self._file = self.path.open("a", buffering=1)  # line by line: a kill loses no row
        self._file.write(",".join(SAMPLE_LOG_COLUMNS) + "\n")

    def add(
        self,
        t_s: float,
        leader_t_s: float | None,
        hold_s: float,
        obstacles_t_s: float | None = None,
        obstacles_used: int = -1,
        ahead_s: float = 0.0,
    ) -> None:
        """A sample at ``t_s`` (whole microseconds on the autopilot's clock), with the leader
        state stamped ``leader_t_s`` (None: no leader state), the hold assumed, and how far
        ahead of ``t_s`` its own state was brought (``[companion] predict_own``)."""
        if self._file is None:
            return
        leader = "" if leader_t_s is None else repr(leader_t_s)
        seen = "" if obstacles_t_s is None else repr(obstacles_t_s)
        # repr: the same floats read back
        self._file.write(f"{t_s!r},{leader},{hold_s!r},{seen},{obstacles_used},{ahead_s!r}\n")
        self.rows += 1

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None
