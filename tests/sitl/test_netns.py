"""The fleet across hosts, built from Linux network namespaces joined by a veth pair: the
simulator and its Zenoh router in one, the companions and their host's own router in the other,
MAVLink over the veth addresses, with signing and the authenticated bus on (docs/deployment.md).

Skipped, saying why, where the machine does not allow namespaces (not root, no ``ip``)."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from mavhelpers import ROOT, free_port_block, until

from sitl.synthetic import with_ports
from usvlink.bus.access import RELAY_USER, vessel_user
from usvlink.mavlink.signing import key_path

SIM_ADDR, CREW_ADDR = "10.231.7.1", "10.231.7.2"
SECONDS = 20.0


def _ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, timeout=10)


def _namespaces_work() -> str | None:
    """Why namespaces cannot be made here, or None."""
    if shutil.which("ip") is None:
        return "no ip command (iproute2)"
    if os.geteuid() != 0:
        return "network namespaces need root"
    probe = f"usvprobe{os.getpid()}"
    try:
        _ip("netns", "add", probe)
    except subprocess.CalledProcessError as exc:
        return f"ip netns add refused: {exc.stderr.decode().strip()}"
    _ip("netns", "del", probe)
    return None


@pytest.fixture
def two_hosts() -> Iterator[tuple[str, str, str]]:
    """Two namespaces, "sim" at 10.231.7.1 and "crew" at 10.231.7.2 on one veth pair: their
    names and the crew's interface."""
    why = _namespaces_work()
    if why is not None:
        pytest.skip(why)
    tag = os.getpid() % 100000
    sim, crew = f"usvsim{tag}", f"usvcrew{tag}"
    try:
        try:
            _ip("netns", "add", sim)
            _ip("netns", "add", crew)
            _ip("link", "add", f"usvs{tag}", "type", "veth", "peer", "name", f"usvc{tag}")
            _ip("link", "set", f"usvs{tag}", "netns", sim)
            _ip("link", "set", f"usvc{tag}", "netns", crew)
            pairs = ((sim, f"usvs{tag}", SIM_ADDR), (crew, f"usvc{tag}", CREW_ADDR))
            for ns, dev, addr in pairs:
                _ip("-n", ns, "addr", "add", f"{addr}/24", "dev", dev)
                _ip("-n", ns, "link", "set", dev, "up")
                _ip("-n", ns, "link", "set", "lo", "up")
        except subprocess.CalledProcessError as exc:
            pytest.skip(f"cannot build the two hosts: {exc.stderr.decode().strip()}")
        yield sim, crew, f"usvc{tag}"
    finally:
        for ns in (sim, crew):
            subprocess.run(["ip", "netns", "del", ns], capture_output=True, timeout=10)


def in_ns(ns: str, *args: str, log: Path) -> subprocess.Popen[bytes]:
    with log.open("wb") as fh:
        return subprocess.Popen(
            ["ip", "netns", "exec", ns, sys.executable, *args],
            cwd=ROOT, stdout=fh, stderr=subprocess.STDOUT,
        )  # fmt: skip


def test_the_fleet_holds_with_its_companions_on_another_host(
    tmp_path: Path, case2_path: Path, two_hosts: tuple[str, str, str]
) -> None:
    sim_ns, crew_ns, crew_dev = two_hosts
    base = free_port_block(7)
    text = with_ports(case2_path.read_text(), base)
    text = text.replace("[mavlink]\n", f'[mavlink]\nhost = "{SIM_ADDR}"\n', 1)
    sim_router = f"tcp/{SIM_ADDR}:{base + 5}"
    text = text.replace(f'listen = ["tcp/127.0.0.1:{base + 5}"]', f'listen = ["{sim_router}"]')
    config = tmp_path / "case2.toml"
    config.write_text(text)
    out = tmp_path / "run"
    crew_router = f"tcp/127.0.0.1:{base + 5}"  # the crew host's own router, on its loopback
    simulator = [
        "-m", "sitl", "run", str(config), "--secure", "--await-companions",
        "--duration", str(SECONDS), "--out", str(out),
    ]  # fmt: skip
    sim = in_ns(sim_ns, *simulator, log=tmp_path / "sim.log")
    crew: list[subprocess.Popen[bytes]] = []
    try:
        creds = out / "credentials"
        until(lambda: (creds / f"{RELAY_USER}.cred").exists(), 60.0, "the run's credentials")
        router = [
            "-m", "usvlink", "bus", "router", str(config), "--listen", crew_router,
            "--connect", sim_router, "--credentials", str(creds / f"{RELAY_USER}.cred"),
            "--dictionary", str(creds / "dictionary.txt"), "--upstream-interface", crew_dev,
        ]  # fmt: skip
        crew.append(in_ns(crew_ns, *router, log=tmp_path / "router.log"))
        for vid in range(4):
            companion = [
                "-m", "usvlink", "control", str(config), "--vessel", str(vid),
                "--connect", crew_router, "--signing-key", str(key_path(out / "keys", vid)),
                "--zenoh-credentials", str(creds / f"{vessel_user(vid)}.cred"),
            ]  # fmt: skip
            crew.append(in_ns(crew_ns, *companion, log=tmp_path / f"companion-{vid}.log"))
        sim.wait(timeout=240)
    finally:
        for p in [sim, *crew]:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in [sim, *crew]:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
    assert sim.returncode == 0, (tmp_path / "sim.log").read_text()[-3000:]
    s = json.loads((out / "summary.json").read_text())
    assert s["constraints_held"] is True, s["violations"]
    for vid in range(4):
        auto = s["autopilots"][str(vid)]
        # every frame signed, over the veth: a follower's setpoints, the leader's heartbeats
        assert auto["signing"]["good"] > (1000 if vid else 10), vid
        assert auto["signing"]["bad"] == 0 and auto["signing"]["unsigned_accepted"] == 0
        hosts = s["wall_clock"]["link_traffic"][str(vid)]["datagrams_by_host"]
        assert set(hosts) == {CREW_ADDR}, hosts  # the companion's datagrams came from the crew
    for vid in (1, 2, 3):
        assert s["controllers"][str(vid)]["link"] == "OK"
