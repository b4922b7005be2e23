"""An authenticated, authorised bus: ``sitl run|fleet --secure``.

Credentials are made for the run (mode 0600); the router admits only sessions that present them
and lets the companion of vessel i publish only under usv/<i>/.
"""

from __future__ import annotations

import stat
import threading
from pathlib import Path

import pytest
from mavhelpers import SitlProcess, free_port_block, pair_fleet_run, until

from sitl.synthetic import pair_toml
from usvlink.bus import keys
from usvlink.bus.access import load_credentials
from usvlink.bus.session import BusConfig, open_session
from usvlink.errors import EndpointError

#: networked runs paced by the wall clock
pytestmark = pytest.mark.realtime


def test_only_authenticated_sessions_and_only_their_own_keys(tmp_path: Path) -> None:
    base = free_port_block(3)
    config = tmp_path / "pair.toml"
    config.write_text(pair_toml(base, base + 2))
    out = tmp_path / "run"
    sim = SitlProcess(config, out, "--secure")
    router = (f"tcp/127.0.0.1:{base + 2}",)
    try:
        creds_dir = out / "credentials"
        # the router's dictionary is written after every party's file
        until(lambda: (creds_dir / "dictionary.txt").exists(), 60.0, "the run's credentials")
        assert stat.S_IMODE((creds_dir / "usv1.cred").stat().st_mode) == 0o600
        with pytest.raises(EndpointError, match="took this session"):
            open_session(BusConfig(connect=router, connect_timeout_s=3.0))  # no credentials
        watcher = open_session(
            BusConfig(
                connect=router,
                connect_timeout_s=10.0,
                credentials=load_credentials(creds_dir / "dashboard.cred"),
            )
        )
        heard: list[str] = []
        lock = threading.Lock()
        own_heard = threading.Event()

        def on_sample(sample: object) -> None:
            text = bytes(sample.payload.to_bytes()).decode()  # type: ignore[attr-defined]
            with lock:
                heard.append(text)
            if text.startswith("own"):
                own_heard.set()

        sub = watcher.declare_subscriber("usv/*/state", on_sample)
        companion = open_session(
            BusConfig(
                connect=router,
                connect_timeout_s=10.0,
                credentials=load_credentials(creds_dir / "usv1.cred"),
            )
        )
        reader = open_session(  # another read-only session (its own puts would stay local)
            BusConfig(
                connect=router,
                connect_timeout_s=10.0,
                credentials=load_credentials(creds_dir / "dashboard.cred"),
            )
        )
        for k in range(100):  # until the subscription has propagated, 10 s at most
            companion.put(keys.state(0), f"forged {k}")
            reader.put(keys.state(1), f"dashboard {k}")
            companion.put(keys.state(1), f"own {k}")
            if own_heard.wait(0.1):
                break
        assert own_heard.is_set(), "the companion's own key never arrived"
        for k in range(5):  # and once more, after the subscription is surely up
            companion.put(keys.state(0), f"forged late {k}")
            companion.put(keys.state(1), f"own late {k}")
        until(lambda: any(h.startswith("own late 4") for h in heard), 10.0, "the last own put")
        with lock:
            assert not any(h.startswith(("forged", "dashboard")) for h in heard), heard
        sub.undeclare()
        reader.close()
        companion.close()
        watcher.close()
    finally:
        rc, *_ = sim.stop()
    assert rc == 0


def test_a_secure_fleet_keeps_its_formation(tmp_path: Path) -> None:
    s = pair_fleet_run(tmp_path, "--secure")
    assert s["constraints_held"] is True and s["all_vessels_controlled"] is True
    assert s["controllers"]["1"]["link"] == "OK"
    assert s["radio"]["delivered"] > 1000  # states flowed through the authorised bus
    assert s["autopilots"]["1"]["signing"]["good"] > 1000


def test_the_scenario_switch_secures_a_run(tmp_path: Path) -> None:
    base = free_port_block(3)
    config = tmp_path / "pair.toml"
    text = pair_toml(base, base + 2)
    assert "[sim]\n" in text
    config.write_text(text.replace("[sim]\n", '[sim]\nsecurity = "secure"\n', 1))
    out = tmp_path / "run"
    sim = SitlProcess(config, out)  # no flag: the scenario says it
    try:
        until(lambda: (out / "credentials" / "usv1.cred").exists(), 60.0, "the run's credentials")
        until(lambda: (out / "keys" / "vessel-1.key").exists(), 10.0, "the run's signing keys")
        with pytest.raises(EndpointError, match="took this session"):
            open_session(BusConfig(connect=(f"tcp/127.0.0.1:{base + 2}",), connect_timeout_s=3.0))
    finally:
        sim.stop()
