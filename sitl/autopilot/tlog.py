"""MAVLink telemetry logs in the .tlog format MAVProxy and mavlogdump.py read.

Each record is a big-endian uint64 timestamp (microseconds since the Unix epoch) followed by
the raw MAVLink frame. Records are collected per loop iteration and written with one system
call, so a stopped process loses at most the iteration it was in.
"""

from __future__ import annotations

import os
import struct
import time
from pathlib import Path

from usvlink.resources import Closing

_STAMP = struct.Struct(">Q")


class TlogWriter(Closing):
    def __init__(self, path: Path) -> None:
        self.path = path
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self._pending = bytearray()
        self.records = 0

    def add(self, frame: bytes, t_unix_s: float | None = None) -> None:
        stamp = time.time() if t_unix_s is None else t_unix_s
        self._pending += _STAMP.pack(int(stamp * 1e6))
        self._pending += frame
        self.records += 1

    def flush(self) -> None:
        if self._pending:
            view = memoryview(self._pending)
            while view:
                written = os.write(self._fd, view)
                view = view[written:]
            self._pending = bytearray()

    def close(self) -> None:
        if self._fd >= 0:
            self.flush()
            os.close(self._fd)
            self._fd = -1
