"""The companion's sample log: what it writes reads back as the same floats."""

from __future__ import annotations

from pathlib import Path

from usvlink.companion.samplelog import SAMPLE_LOG_COLUMNS, SampleLog


def test_rows_read_back_as_the_same_floats(tmp_path: Path) -> None:
    path = tmp_path / "samples-1.csv"
    t = 1_234_567 * 1e-6  # a whole-microsecond ODOMETRY stamp, as the companion has it
    hold = 40_000 / 1e6
    with SampleLog(path) as log:
        log.add(t, t - 0.005, hold, 1.2, 3, (0.1 + 0.2) / 100)
        log.add(t + 0.005, None, 0.005)
        assert log.rows == 2
    lines = path.read_text().splitlines()
    assert lines[0] == ",".join(SAMPLE_LOG_COLUMNS)
    first = lines[1].split(",")
    assert float(first[0]) == t and float(first[1]) == t - 0.005 and float(first[2]) == hold
    assert first[3:5] == ["1.2", "3"] and float(first[5]) == (0.1 + 0.2) / 100
    assert lines[2].split(",")[5] == "0.0"  # not brought ahead
    assert lines[2].split(",")[1] == ""  # no leader state


def test_each_process_writes_its_header(tmp_path: Path) -> None:
    path = tmp_path / "samples-1.csv"
    for _ in range(2):
        with SampleLog(path) as log:
            log.add(1.0, 0.995, 0.005)
    assert path.read_text().count(",".join(SAMPLE_LOG_COLUMNS)) == 2
