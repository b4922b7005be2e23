"""Run-directory records written as a run goes: ``usvlink.rundir.RowLog``."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from usvlink.rundir import RowLog, read_timeseries


def test_a_row_log_makes_its_file_at_the_first_rows_and_appends_what_follows(
    tmp_path: Path,
) -> None:
    path = tmp_path / "outputs-1.csv"
    with RowLog(path, ("t_ms", "source")) as log:
        log.flush()
        assert not path.exists()  # no rows yet: no file
        log.add(1018, 1)
        log.flush()
        assert read_timeseries(path)["t_ms"].tolist() == [1018.0]
        log.add(4157, 0)
        log.add(4232, 1)
    cols = read_timeseries(path)  # the rows added after the last flush are written on close
    assert np.array_equal(cols["t_ms"], [1018, 4157, 4232])
    assert np.array_equal(cols["source"], [1, 0, 1])


def test_a_row_log_without_a_path_keeps_nothing(tmp_path: Path) -> None:
    with RowLog(None, ("t_ms", "source")) as log:
        log.add(1, 1)
        log.flush()
    assert list(tmp_path.iterdir()) == []
