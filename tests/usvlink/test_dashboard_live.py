"""The real commands in a pseudo-terminal (pexpect), as an operator runs them."""

from __future__ import annotations

import json
import re
import socket
import sys
import time
from pathlib import Path
from typing import Any

import pexpect
import pytest
from mavhelpers import ROOT, free_port_block
from pymavlink import mavutil

from sitl.synthetic import with_ports
from usvlink.mavlink.codec import MAV, DatagramParser

#: networked runs paced by the wall clock
pytestmark = pytest.mark.realtime

TIME = re.compile(rb"t = (\d+\.\d) s")


def spawn(args: list[str]) -> pexpect.spawn:
    return pexpect.spawn(
        sys.executable,
        args,
        cwd=str(ROOT),
        dimensions=(40, 120),
        timeout=120,
        env={"TERM": "xterm-256color", "PATH": "/usr/bin:/bin", "HOME": str(Path.home())},
    )


def paper_fleet_config(tmp_path: Path, case2_path: Path) -> tuple[Path, int]:
    base = free_port_block(7)
    config = tmp_path / "case2.toml"
    config.write_text(with_ports(case2_path.read_text(), base))
    return config, base


def test_fleet_with_dashboard_updates_and_ctrl_c_stops_everything(
    tmp_path: Path, case2_path: Path
) -> None:
    config, base = paper_fleet_config(tmp_path, case2_path)
    out = tmp_path / "run"
    # the operator's ground station holds the GCS stream's port (QGroundControl's 14550 here
    # base + 4) from before the fleet starts: the dashboard must read a stream of its own
    operator = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    operator.bind(("127.0.0.1", base + 4))
    operator.settimeout(0.2)
    child = spawn(["-m", "sitl", "fleet", str(config), "--out", str(out), "--duration", "120"])
    child.expect(rb"RUNNING", timeout=120)
    parser = DatagramParser()
    heard: set[int] = set()
    deadline = time.monotonic() + 10.0
    while heard != {1, 2, 3, 4} and time.monotonic() < deadline:
        try:
            data = operator.recv(65535)
        except TimeoutError:
            continue
        heard |= {m.get_srcSystem() for m in parser.parse(data) if m.get_type() == "HEARTBEAT"}
    operator.close()
    assert heard == {1, 2, 3, 4}  # every vessel on the operator's port
    times, frames = [], 0
    end = time.monotonic() + 3.0
    while time.monotonic() < end:
        child.expect([TIME, pexpect.TIMEOUT], timeout=1.0)
        if child.match not in (None, pexpect.TIMEOUT):
            times.append(float(child.match.group(1)))
            frames += 1
    assert len(set(times)) >= 3 and times[-1] > times[0]  # the view updates
    assert frames >= 4 * 3 - 2  # at least 4 refreshes a second
    child.expect(rb"MANUAL", timeout=10)
    child.expect(rb"AUTO", timeout=10)
    assert b"Address already in use" not in child.before  # the dashboard's stream is its own

    stopped = time.monotonic()
    child.sendintr()  # Ctrl-C at the terminal: the whole foreground process group
    child.expect(pexpect.EOF, timeout=10)
    elapsed = time.monotonic() - stopped
    child.close()
    assert child.exitstatus == 0
    assert elapsed < 3.0
    # no process, the dashboard's or a companion's, aborted on its way out
    assert b"FATAL" not in child.before and b"rethrown" not in child.before
    summary = json.loads((out / "summary.json").read_text())
    assert summary["constraints_held"] is True
    assert set(summary["pairs"]) == {"1-0", "2-0", "3-2"}
    assert set(summary["controllers"]) == {"0", "1", "2", "3"}
    for vid in range(4):
        log = mavutil.mavlink_connection(str(out / f"vessel-{vid}.tlog"))
        count = 0
        while log.recv_match() is not None:
            count += 1
        assert count > 100
        assert (out / f"companion-{vid}.log").exists()
    # every port is free again
    for port in (*range(base, base + 5), base + 6):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", port))
        s.close()
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    s.bind(("127.0.0.1", base + 5))
    s.close()


def test_a_fleet_run_with_its_dashboard_ends_by_itself_cleanly(
    tmp_path: Path, case2_path: Path
) -> None:
    """At the natural end of a run (once printed ``FATAL: exception not rethrown``): exit 0,
    no fatal message from any process, the summary written. In lockstep, so that a busy
    machine cannot change the run. The dashboard is waited for by its header, which its first
    frame draws: a lockstep run of 8 s can end within a second, before a frame says RUNNING
    (CI on a clean clone once missed it)."""
    config, _ = paper_fleet_config(tmp_path, case2_path)
    out = tmp_path / "run"
    child = spawn(
        ["-m", "sitl", "fleet", str(config), "--out", str(out), "--duration", "8",
         "--lockstep"]
    )  # fmt: skip
    child.expect(rb"alarms", timeout=120)
    child.expect(pexpect.EOF, timeout=60)
    child.close()
    assert child.exitstatus == 0
    assert b"FATAL" not in child.before and b"rethrown" not in child.before
    assert json.loads((out / "summary.json").read_text())["constraints_held"] is True


def test_dashboard_alone_waits_and_q_quits(tmp_path: Path, case2_path: Path) -> None:
    config, _ = paper_fleet_config(tmp_path, case2_path)
    child = spawn(["-m", "usvlink", "dashboard", str(config), "--mavlink", "none"])
    child.expect(rb"WAITING", timeout=60)
    child.expect(rb"none", timeout=10)  # the hb column: no autopilot heard
    child.send("q")
    child.expect(pexpect.EOF, timeout=5)
    child.close()
    assert child.exitstatus == 0
    assert b"FATAL" not in child.before


def qgc_startup(conn: Any, sysid: int, timeout_s: float) -> float:
    """What QGroundControl does when a vehicle appears, on the fleet GCS stream: its
    heartbeat, AUTOPILOT_VERSION, the full parameter list, the mission, home. Seconds taken."""
    start = time.monotonic()
    deadline = start + timeout_s

    def recv(kind: str, check: Any = lambda m: True) -> Any:
        while time.monotonic() < deadline:
            m = conn.recv_match(type=kind, blocking=True, timeout=0.1)
            if m is not None and m.get_srcSystem() == sysid and check(m):
                return m
        raise AssertionError(f"sysid {sysid}: no {kind} within {timeout_s} s")

    recv("HEARTBEAT")
    conn.mav.command_long_send(sysid, 1, MAV.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0)
    recv("AUTOPILOT_VERSION")
    conn.mav.param_request_list_send(sysid, 1)
    first = recv("PARAM_VALUE")
    seen = {first.param_index}
    while len(seen) < first.param_count:
        seen.add(recv("PARAM_VALUE").param_index)
    conn.mav.mission_request_list_send(sysid, 1, 0)
    count = recv("MISSION_COUNT").count
    for seq in range(count):
        conn.mav.mission_request_int_send(sysid, 1, seq, 0)
        recv("MISSION_ITEM_INT", lambda m, seq=seq: m.seq == seq)
    conn.mav.mission_ack_send(sysid, 1, 0, 0)
    conn.mav.command_long_send(sysid, 1, MAV.MAV_CMD_REQUEST_MESSAGE, 0, 242, 0, 0, 0, 0, 0, 0)
    recv("HOME_POSITION")
    return time.monotonic() - start


def test_a_ground_station_starts_up_on_every_vessel_within_5_s_while_the_dashboard_runs(
    tmp_path: Path, case2_path: Path
) -> None:
    config, base = paper_fleet_config(tmp_path, case2_path)
    gcs = mavutil.mavlink_connection(
        f"udpin:127.0.0.1:{base + 4}", source_system=255, source_component=190
    )
    child = spawn(["-m", "sitl", "fleet", str(config), "--out", str(tmp_path / "run"),
                   "--duration", "120"])  # fmt: skip
    try:
        child.expect(rb"RUNNING", timeout=120)
        taken = {sysid: qgc_startup(gcs, sysid, 5.0) for sysid in (1, 2, 3, 4)}
        print(f"ground-station startup, s per sysid: {taken}")  # shown with pytest -s
        assert all(t < 5.0 for t in taken.values()), taken
        child.expect(rb"AUTO", timeout=10)  # the dashboard still hears the fleet
    finally:
        gcs.close()
        child.sendintr()
        child.expect(pexpect.EOF, timeout=10)
        child.close()
    assert child.exitstatus == 0
