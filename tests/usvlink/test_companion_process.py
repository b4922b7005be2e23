"""Companion controllers as real processes, over real MAVLink sockets and a real Zenoh router.

The pieces are run as a user runs them by hand: ``sitl run`` (simulator, router, radio) and one
``usvlink control`` per vessel; the test watches ``usv/<id>/diag`` on its own Zenoh session.
"""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mavhelpers import ROOT, SitlProcess, free_port_block, until

from sitl.synthetic import pair_toml
from usvlink.bus import keys
from usvlink.bus.codec import (
    ObstacleReport,
    VesselState,
    decode_diag,
    decode_state,
    encode_obstacles,
    encode_state,
)
from usvlink.bus.session import BusConfig, open_session
from usvlink.companion.autopilot_params import AUDITED, CHANNEL_RANGES
from usvlink.rundir import read_timeseries

#: networked runs paced by the wall clock
pytestmark = pytest.mark.realtime


class Watcher:
    """Keeps every diagnostics and state message of the fleet, from its own Zenoh session."""

    def __init__(self, zenoh_port: int) -> None:
        self.session = open_session(BusConfig(connect=(f"tcp/127.0.0.1:{zenoh_port}",)))
        self.diag: dict[int, list[dict[str, Any]]] = {}
        self.states: dict[int, list[Any]] = {}
        self.lock = threading.Lock()
        self.subs = [
            self.session.declare_subscriber(keys.ALL_DIAG, self._on_diag),
            self.session.declare_subscriber(keys.ALL_STATES, self._on_state),
        ]

    def _on_diag(self, sample: Any) -> None:
        d = decode_diag(sample.payload.to_bytes())
        with self.lock:
            self.diag.setdefault(d["vessel"], []).append(d)

    def _on_state(self, sample: Any) -> None:
        s = decode_state(sample.payload.to_bytes())
        with self.lock:
            self.states.setdefault(s.vessel_id, []).append(s)

    def latest(self, vessel: int) -> dict[str, Any] | None:
        with self.lock:
            items = self.diag.get(vessel)
            return items[-1] if items else None

    def until(self, check: Callable[[], bool], timeout_s: float, what: str) -> None:
        until(check, timeout_s, what)

    def close(self) -> None:
        for s in self.subs:
            s.undeclare()
        self.session.close()


def router_up(port: int) -> bool:
    try:
        socket.create_connection(("127.0.0.1", port), timeout=0.2).close()
    except OSError:
        return False
    return True


def companion(config: Path, vessel: int, log: Path) -> subprocess.Popen[bytes]:
    return subprocess.Popen(
        [sys.executable, "-m", "usvlink", "control", str(config), "--vessel", str(vessel)],
        cwd=ROOT,
        stdout=log.open("wb"),
        stderr=subprocess.STDOUT,
    )


@pytest.fixture
def pair(tmp_path: Path, request: pytest.FixtureRequest) -> Iterator[dict[str, Any]]:
    """Simulator + router for the paper's pair 1-0; options via ``@pytest.mark.pair(...)``."""
    marker = request.node.get_closest_marker("pair")
    options = dict(marker.kwargs) if marker else {}
    base = free_port_block(3)
    zport = base + 2
    config = tmp_path / "pair.toml"
    config.write_text(pair_toml(base, zport, **options))
    info: dict[str, Any] = {"sim": SitlProcess(config, tmp_path / "run")}
    procs: dict[int, subprocess.Popen[bytes]] = {}
    watcher = None
    try:
        until(lambda: router_up(zport), 90.0, "the simulator's Zenoh router")
        for v in (0, 1):
            procs[v] = companion(config, v, tmp_path / f"companion-{v}.log")
        watcher = Watcher(zport)
        watcher.until(lambda: watcher.latest(1) is not None, 90.0, "diagnostics from vessel 1")
        info.update(config=config, procs=procs, watch=watcher, tmp=tmp_path, zport=zport)
        yield info
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for p in procs.values():
            try:
                p.wait(timeout=5)
            except subprocess.TimeoutExpired:
                p.kill()
        if watcher is not None:
            watcher.close()
        info["sim"].stop()


def test_follower_keeps_formation_and_publishes_diagnostics(pair: dict[str, Any]) -> None:
    w: Watcher = pair["watch"]
    w.until(lambda: (w.latest(1) or {}).get("t_s", 0) > 8.0, 30.0, "8 s of simulated time")
    d = w.latest(1)
    assert d is not None
    assert d["link"] == "OK"
    assert d["autopilot"]["mode"] == 0 and d["autopilot"]["armed"]
    assert d["telemetry_rate_hz"] == pytest.approx(200.0, rel=0.1)
    assert 3.0 < d["distance_m"] < 5.5
    assert d["bad_payloads"] == 0
    for key in ("errors", "z", "bounds", "tau_u_n", "tau_r_nm", "leader_age_s", "latency_ms_p99"):
        assert key in d
    # the leader's companion publishes its state from its telemetry, 200 samples a second
    with w.lock:
        leader = list(w.states[0])
    span = leader[-1].stamp_s - leader[0].stamp_s
    assert (len(leader) - 1) / span == pytest.approx(200.0, rel=0.1)
    assert leader[-1].north_m > 1.0  # the leader runs its path in AUTO


@pytest.mark.pair(leader_speed_mps=1.0, follower_max_surge_n=0.5, radio_range_m=8.0)
def test_out_of_radio_range_is_link_lost_within_the_age_limit(pair: dict[str, Any]) -> None:
    """A leader faster than its follower leaves radio range: LINK_LOST, then zero thrust."""
    w: Watcher = pair["watch"]
    w.until(lambda: (w.latest(1) or {}).get("link") == "LINK_LOST", 60.0, "LINK_LOST")
    with w.lock:
        history = list(w.diag[1])
        states = {s.stamp_s: s for s in w.states[0]}, {s.stamp_s: s for s in w.states[1]}
    first_lost = next(d for d in history if d["link"] == "LINK_LOST")
    # when did the true distance pass the 8 m range? from the two vessels' published states,
    # their UTC stamps on the follower's telemetry clock
    utc_offset_s = first_lost["utc_offset_us"] * 1e-6
    lead, foll = (sorted(d.values(), key=lambda m: m.stamp_s) for d in states)
    t_f = np.array([m.stamp_s for m in foll]) - utc_offset_s
    t_l = np.array([m.stamp_s for m in lead]) - utc_offset_s
    north = np.interp(t_f, t_l, [m.north_m for m in lead]) - [m.north_m for m in foll]
    east = np.interp(t_f, t_l, [m.east_m for m in lead]) - [m.east_m for m in foll]
    beyond = np.nonzero((np.hypot(north, east) >= 8.0) & (t_f <= t_l[-1]))[0]
    assert len(beyond), "the pair never left radio range"
    crossing = t_f[beyond[0]]
    delay = first_lost["t_s"] - crossing
    assert 0.25 - 0.02 <= delay <= 0.25 + 0.1 + 0.05  # max age, plus one diag period, plus slack
    assert first_lost["leader_age_s"] > 0.25
    # after hold_last_s the follower commands zero thrust (and stays armed, MANUAL)
    w.until(lambda: (w.latest(1) or {})["t_s"] > first_lost["t_s"] + 1.0, 10.0, "1 s later")
    assert w.latest(1)["autopilot"]["mode"] == 0  # type: ignore[index]


def test_malformed_payload_on_a_state_key_is_counted_and_ignored(pair: dict[str, Any]) -> None:
    w: Watcher = pair["watch"]
    w.until(lambda: (w.latest(1) or {}).get("link") == "OK", 30.0, "link OK")
    before = w.latest(1)
    assert before is not None
    key = keys.heard(keys.radio_prefix(1), keys.state(0))
    for junk in (b"", b"UV\x01\x01short", b"\xff" * 70, b"UV\x09\x01" + bytes(66)):
        w.session.put(key, junk)
    w.until(lambda: (w.latest(1) or {}).get("bad_payloads", 0) >= 4, 10.0, "4 bad payloads counted")
    after = w.latest(1)
    assert after is not None
    assert after["link"] == "OK"
    assert after["samples"] > before["samples"]
    assert pair["procs"][1].poll() is None


def test_controller_killed_and_restarted_resumes(pair: dict[str, Any]) -> None:
    w: Watcher = pair["watch"]
    w.until(lambda: (w.latest(1) or {}).get("link") == "OK", 30.0, "link OK")
    victim = pair["procs"][1]
    victim.send_signal(signal.SIGKILL)
    victim.wait(timeout=5)
    with w.lock:
        n_states = len(w.states[1])
        killed_at = w.states[1][-1].stamp_s
    # the autopilot fails safe to HOLD once its GCS (the companion) is silent: 2 s
    # (FS_GCS_TIMEOUT) and then 1.5 s (FS_TIMEOUT) of simulated time
    w.until(lambda: w.states[0][-1].stamp_s > killed_at + 4.0, 20.0, "4 s of simulated time later")
    with w.lock:
        assert len(w.states[1]) == n_states  # nobody publishes vessel 1 any more
    pair["procs"][1] = companion(pair["config"], 1, pair["tmp"] / "companion-1b.log")
    w.until(
        lambda: (
            (d := w.latest(1)) is not None
            and d["utc_offset_us"] is not None
            and d["t_s"] + d["utc_offset_us"] * 1e-6 > killed_at + 1.0  # the bus's UTC
            and d["link"] == "OK"
            and d["autopilot"]["mode"] == 0
            and d["samples"] > 50
        ),
        60.0,
        "the restarted controller commanding again in MANUAL",
    )
    with w.lock:
        restarted = [s for s in w.states[1] if s.stamp_s > killed_at + 1.0]
    assert restarted and restarted[0].seq < 50  # a new process: its sequence starts again
    # the autopilot did fail safe meanwhile (its own record)
    pair["sim"].stop()
    summary = json.loads((pair["tmp"] / "run" / "summary.json").read_text())
    assert summary["autopilots"]["1"]["counters"]["failsafe"] >= 1
    series = read_timeseries(pair["tmp"] / "run" / "vessel-1.csv")
    assert (series["mode"] == 4).any() and (series["mode"][-10:] == 0).all()


def test_autopilot_reboot_is_detected_and_the_pair_reforms(pair: dict[str, Any]) -> None:
    """A new simulator under running companions: their telemetry clock starts again at 0."""
    w: Watcher = pair["watch"]
    w.until(
        lambda: (d := w.latest(1)) is not None and d["link"] == "OK" and d["t_s"] > 4.0,
        30.0,
        "the pair in formation for 4 s",
    )
    before = w.latest(1)
    assert before is not None and before["clock_restarts"] == 0
    assert sorted(before["autopilot_params"]) == sorted((*AUDITED, *CHANNEL_RANGES))
    rc, *_ = pair["sim"].stop()
    assert rc == 0
    pair["sim"] = SitlProcess(pair["config"], pair["tmp"] / "run2")

    def reformed() -> bool:
        sim = pair["sim"].proc
        if sim.poll() is not None:
            raise AssertionError(f"the new simulator exited {sim.returncode}: {sim.stderr.read()}")
        d, lead = w.latest(1), w.latest(0)
        return (
            d is not None
            and lead is not None
            and d["clock_restarts"] >= 1
            and lead["clock_restarts"] >= 1
            and d["t_s"] < before["t_s"]
            and d["t_s"] > 2.0
            and d["link"] == "OK"
            and d["autopilot"]["mode"] == 0
            and d["autopilot"]["armed"]
            # forgotten at the restart and read again from the new autopilot
            and sorted(d["autopilot_params"]) == sorted((*AUDITED, *CHANNEL_RANGES))
        )

    w.until(reformed, 90.0, "both companions resynchronised, the follower in formation again")
    d = w.latest(1)
    assert d is not None and 3.0 < d["distance_m"] < 5.5
    assert pair["procs"][0].poll() is None and pair["procs"][1].poll() is None


def forged_state(vessel_id: int, stamp_s: float, **kw: float) -> bytes:
    fields = dict(north_m=0.0, east_m=0.0, psi_rad=0.0, u_mps=0.0, v_mps=0.0, r_radps=0.0)
    fields.update(kw)
    return encode_state(
        VesselState(vessel_id, 1_000_000, stamp_s, fields["north_m"], fields["east_m"], 63.0,
                    10.0, fields["psi_rad"], fields["u_mps"], fields["v_mps"], fields["r_radps"])
    )  # fmt: skip


def test_forged_states_and_reports_are_refused_and_counted(pair: dict[str, Any]) -> None:
    """A state stamped 1e9 s ahead, an empty obstacle report stamped 1e9 s ahead, states 0.2 s
    ahead and one at north = 1e308: none is taken, the link stays OK on the real leader's
    states."""
    w: Watcher = pair["watch"]
    w.until(lambda: (w.latest(1) or {}).get("link") == "OK", 30.0, "link OK")
    state_key = keys.heard(keys.radio_prefix(1), keys.state(0))
    obstacle_key = keys.heard(keys.radio_prefix(1), keys.obstacles(1))
    t_now = (w.latest(1) or {})["t_s"]
    utc_now = w.states[0][-1].stamp_s  # the bus's stamps are UTC
    w.session.put(state_key, forged_state(0, utc_now + 1e9))
    w.session.put(obstacle_key, encode_obstacles(ObstacleReport(1, 1, utc_now + 1e9, ())))
    w.session.put(state_key, forged_state(0, utc_now - 0.1, north_m=1e308))
    for k in range(20):
        w.session.put(state_key, forged_state(0, utc_now + 0.2 + 0.05 * k, north_m=-3.0))

    def counted() -> bool:
        d = w.latest(1) or {}
        rejected = d.get("rejected", {})
        return rejected.get("future_stamp", 0) >= 2 and rejected.get("implausible", 0) >= 1

    w.until(counted, 15.0, "the forgeries counted by reason")
    w.until(
        lambda: (w.latest(1) or {}).get("t_s", 0.0) > t_now + 2.0, 15.0, "2 s of simulated time"
    )
    d = w.latest(1)
    assert d is not None and d["link"] == "OK"
    assert d["leader_age_s"] is not None and 0.0 <= d["leader_age_s"] < 0.25
    assert d["obstacle_age_s"] is None or d["obstacle_age_s"] < 1.0
    assert d["controller_errors"] == 0
    assert 3.0 < d["distance_m"] < 5.5
    assert pair["procs"][1].poll() is None
