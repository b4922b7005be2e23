"""MAVProxy 1.8 (pexpect) against ``sitl run``, as an ArduPilot user drives a Rover with it:
the parameter download starts at once, ``param set`` takes effect, ``rc 3 1700`` alone moves
the boat in MANUAL."""

from __future__ import annotations

from pathlib import Path

import pytest
from mavhelpers import SitlProcess, free_port_block, mavproxy_tool, spawn_mavproxy, until

from sitl.autopilot.params import parse_parm
from sitl.synthetic import GCS_ONLY_PARAMS, line_fleet_toml
from usvlink.rundir import read_timeseries

#: networked runs paced by the wall clock
pytestmark = pytest.mark.realtime


def test_mavproxy_parameters_and_rc_override(tmp_path: Path) -> None:
    mavproxy = mavproxy_tool()
    base = free_port_block(2)
    scenario = tmp_path / "line.toml"
    # MAVProxy's rc command repeats its override once a second: the firmware's 3 s lifetime
    params = {**GCS_ONLY_PARAMS, "FS_GCS_ENABLE": 0, "RC_OVERRIDE_TIME": 3.0}
    scenario.write_text(line_fleet_toml(2, base, "", {"ODOMETRY": 10.0}, params=params))
    home = tmp_path / "home"
    home.mkdir()
    sim = SitlProcess(scenario, tmp_path / "run")
    child = None
    try:
        until(lambda: (tmp_path / "run" / "vessel-1.tlog").exists(), 60.0, "the simulator up")
        child = spawn_mavproxy(mavproxy, base + 1, 2, home, tmp_path)
        # the parameters arrive without waiting for MAVLink FTP (it is refused at once)
        child.expect(r"Received \d+ parameters", timeout=10)
        child.sendline("param set FS_TIMEOUT 2")
        child.sendline("param show FS_TIMEOUT")
        child.expect(r"FS_TIMEOUT\s+2\.0", timeout=5)
        child.sendline("mode MANUAL")
        child.expect("MANUAL", timeout=5)
        child.sendline("arm throttle")
        child.expect("COMPONENT_ARM_DISARM: ACCEPTED", timeout=8)
        child.sendline("rc 3 1700")  # the other channels go out as 0: released
        until(
            lambda: _surge_speed(tmp_path / "run" / "vessel-1.csv") > 0.1,
            15.0,
            "the boat under way on rc 3 alone",
        )
    finally:
        if child is not None:
            child.close(force=True)
        rc, *_ = sim.stop()
    assert rc == 0
    saved = parse_parm((tmp_path / "run" / "vessel-1.parm").read_text())
    assert saved["FS_TIMEOUT"] == 2.0  # the run's parameters as they ended


def _surge_speed(path: Path) -> float:
    """The latest surge speed in a vessel CSV the simulator writes once a simulated second."""
    if not path.exists():
        return 0.0
    try:
        u = read_timeseries(path)["u_mps"]
    except Exception:  # a row being written
        return 0.0
    return float(u[-1]) if len(u) else 0.0
