"""A route uploaded with MAVProxy's ``wp load`` during a fleet run replaces the leader's path:
``wp list`` reads it back, the leader sails it in AUTO to every waypoint, and its follower keeps
the formation's bounds (``sitl fleet`` with its companions, real MAVProxy, real UDP)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import warnings
from pathlib import Path

import pytest
from mavhelpers import ROOT, free_port_block, mavproxy_tool, spawn_mavproxy, until

from sitl.synthetic import pair_toml
from usvlink.geodesy import Datum, geodetic_to_ned, ned_to_geodetic
from usvlink.rundir import read_timeseries

#: networked runs paced by the wall clock
pytestmark = pytest.mark.realtime

DATUM = Datum(63.4305, 10.3951)  # pair_toml's datum
#: the route after home, north/east metres: legs of 4-5 m, turns of 37-74 degrees
ROUTE = [(6.0, 0.0), (10.0, 3.0), (14.0, 3.0), (18.0, 0.0)]
WP_RADIUS_M = 1.0


def qgc_wpl(points: list[tuple[float, float]]) -> str:
    """A QGC WPL 110 file (MAVProxy's ``wp load`` format): home, then NAV_WAYPOINTs."""
    lines = ["QGC WPL 110"]
    for seq, (n, e) in enumerate([(0.0, 0.0), *points]):
        lat, lon = ned_to_geodetic(n, e, DATUM)
        frame = 0 if seq == 0 else 3  # home absolute; waypoints relative altitude
        lines.append(f"{seq}\t{int(seq == 0)}\t{frame}\t16\t0\t0\t0\t0\t{lat:.8f}\t{lon:.8f}\t0\t1")
    return "\n".join(lines) + "\n"


def _sailed(run: Path) -> float:
    path = run / "vessel-0.csv"
    if not path.exists():
        return 0.0
    try:
        with warnings.catch_warnings():  # an empty file before the first row
            warnings.simplefilter("ignore")
            t = read_timeseries(path)["t_s"]
    except Exception:  # a row being written
        return 0.0
    return float(t[-1]) if len(t) else 0.0


def test_a_route_loaded_during_a_run_is_sailed_and_the_formation_kept(tmp_path: Path) -> None:
    mavproxy = mavproxy_tool()
    base = free_port_block(3)
    config = tmp_path / "pair.toml"
    # sampled as the realistic scenario is (50 Hz, its outer-gain cap), the tuning that holds
    # through Rover's 50 Hz reads of its setpoints. The paper's 200 Hz tuning, of which Rover
    # acts on one setpoint in four, kept the pair 1.79-2.48 m apart through this route in three
    # runs of four on 2026-12-18 and came to 1.44 m (R 1.5 m) in the fourth, as the route's
    # start, which the wall clock decides, fell; this tuning kept 2.50-3.21 m in four
    pair = pair_toml(
        base,
        base + 2,
        params={"WP_SPEED": 0.4},
        control_rate_hz=50.0,
        outer_gain_per_sample_max=1.25,
    )
    config.write_text(pair)
    (tmp_path / "route.txt").write_text(qgc_wpl(ROUTE))
    run = tmp_path / "run"
    fleet = subprocess.Popen(
        [sys.executable, "-m", "sitl", "fleet", str(config), "--headless",
         "--duration", "68", "--speedup", "2", "--out", str(run)],
        cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
    )  # fmt: skip
    child = None
    try:
        until(lambda: _sailed(run) > 6.0, 120.0, "the leader on its scripted path")
        child = spawn_mavproxy(mavproxy, base, 1, tmp_path, tmp_path)
        child.expect(r"Received \d+ parameters", timeout=15)
        child.sendline("wp load route.txt")
        child.expect("Sent all 5 waypoints", timeout=10)
        child.sendline("wp list")
        child.expect("Saved 5 waypoints", timeout=10)
        child.close(force=True)
        child = None
        _, err = fleet.communicate(timeout=120)
        assert fleet.returncode == 0, err
    finally:
        if child is not None:
            child.close(force=True)
        if fleet.poll() is None:
            fleet.kill()
            fleet.wait()
    # the route as the vehicle gave it back (MAVProxy's way.txt): home, then our waypoints
    listed = [line.split("\t") for line in (tmp_path / "way.txt").read_text().splitlines()[1:]]
    assert len(listed) == 5
    assert [int(row[2]) for row in listed] == [0, 3, 3, 3, 3]  # Rover's frames: GLOBAL, REL_ALT
    for (n, e), row in zip(ROUTE, listed[1:], strict=True):
        got = geodetic_to_ned(float(row[8]), float(row[9]), DATUM)
        # way.txt keeps 6 decimals: half of 1e-6 degree is 5.6 cm north, 2.5 cm east here
        assert math.dist(got, (n, e)) < 0.065
    summary = json.loads((run / "summary.json").read_text())
    assert summary["autopilots"]["0"]["counters"]["waypoints_reached"] == len(ROUTE)
    assert summary["constraints_held"] is True, summary["violations"]
    assert summary["all_vessels_controlled"] is True
    track = read_timeseries(run / "vessel-0.csv")
    for n, e in ROUTE:  # the leader's recorded truth passed by every waypoint
        xy = zip(track["x_m"], track["y_m"], strict=True)
        closest = min(math.hypot(x - n, y - e) for x, y in xy)
        assert closest < WP_RADIUS_M + 0.3, (n, e, closest)
