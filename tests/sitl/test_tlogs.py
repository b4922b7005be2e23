"""One tlog per link: each vessel's own link in ``vessel-<id>.tlog``, the fleet GCS stream in
``gcs.tlog``, both ways. pymavlink's own ``mavloss.py`` reads each true (0 % on loopback), and a
STATUSTEXT sent on both links appears once in each log (``sitl run``, real UDP)."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from mavhelpers import SitlProcess, command, connect, free_port_block, gcs_heartbeat, until
from pymavlink import mavutil

from sitl.synthetic import line_fleet_toml
from usvlink.mavlink.codec import MAV

#: networked runs paced by the wall clock
pytestmark = pytest.mark.realtime

VESSELS = 2


def mavloss(path: Path) -> tuple[int, int]:
    """(packets, lost) as ``mavloss.py`` prints them."""
    tool = shutil.which("mavloss.py", path=str(Path(sys.executable).parent))
    assert tool is not None, "pymavlink's mavloss.py"
    out = subprocess.run(
        [sys.executable, tool, str(path)], capture_output=True, text=True, timeout=60, check=True
    ).stdout
    found = re.search(r"Total: (\d+) packets, (\d+) lost", out)
    assert found, out
    return int(found.group(1)), int(found.group(2))


def texts(path: Path, text: str) -> int:
    log = mavutil.mavlink_connection(str(path))
    n = 0
    while (m := log.recv_match(type="STATUSTEXT")) is not None:
        n += m.text == text
    return n


def test_each_link_has_its_own_tlog_and_mavloss_reads_it_true(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # MAVLink 2 from the first frame: pymavlink otherwise starts in MAVLink 1 and, on hearing
    # MAVLink 2, starts its sequence again at 0 (what mavloss would count as loss of ours)
    monkeypatch.setenv("MAVLINK20", "1")
    mavutil.set_dialect(mavutil.current_dialect)
    base = free_port_block(VESSELS + 1)
    gcs_port = base + VESSELS
    scenario = tmp_path / "line.toml"
    scenario.write_text(line_fleet_toml(VESSELS, base, f"127.0.0.1:{gcs_port}"))
    gcs = mavutil.mavlink_connection(
        f"udpin:127.0.0.1:{gcs_port}", source_system=245, source_component=190
    )
    sim = SitlProcess(scenario, tmp_path / "run")
    try:
        # once its tlog exists the simulator's sockets are bound: nothing we send is lost
        until(lambda: (tmp_path / "run" / "vessel-1.tlog").exists(), 60.0, "the simulator up")
        companion = connect(base + 1, sysid=255, compid=191)  # vessel 1's own link
        seen: dict[str, int] = {"own": 0, "gcs": 0}

        def heard(own: int, on_gcs: int) -> bool:
            """Beat and read both links (a socket left unread drops); vessel 1's heartbeats
            heard so far, at least ``own`` and ``on_gcs``?"""
            gcs_heartbeat(companion)
            gcs_heartbeat(gcs)
            for key, conn in (("own", companion), ("gcs", gcs)):
                while (m := conn.recv_match(blocking=False)) is not None:
                    seen[key] += m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 2
            return seen["own"] >= own and seen["gcs"] >= on_gcs

        until(lambda: heard(1, 1), 60.0, "vessel 1 on both links")
        ack = command(companion, 2, MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert ack.result == MAV.MAV_RESULT_ACCEPTED
        more = seen["own"] + 3
        until(lambda: heard(more, 0), 10.0, "three more heartbeats")
    finally:
        rc, _, _, err = sim.stop()
        gcs.close()
    assert rc == 0, err
    run = tmp_path / "run"
    assert sorted(p.name for p in run.glob("*.tlog")) == [
        "gcs.tlog",
        "vessel-0.tlog",
        "vessel-1.tlog",
    ]
    assert mavloss(run / "vessel-0.tlog")[1] == 0  # no peer: what it sent, in sequence
    for name in ("vessel-1.tlog", "gcs.tlog"):
        packets, lost = mavloss(run / name)
        assert packets > 100 and lost == 0, (name, packets, lost)
        assert texts(run / name, "Armed") == 1, name  # sent on both links, logged once in each
    # the GCS stream's log holds both vessels, and what the ground station sent
    log = mavutil.mavlink_connection(str(run / "gcs.tlog"))
    sources = set()
    while (m := log.recv_match()) is not None:
        sources.add(m.get_srcSystem())
    assert sources == {1, 2, 245}
