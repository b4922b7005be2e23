"""The fuzz and fault campaign (bench/adversary.py) in a short form, against the paper's Case 2.

One fleet, signed and on the authenticated bus, takes MAVLink datagrams of every kind on vessel
1's port, bad payloads from an insider and forgeries from stolen credentials on its receive
keys, intruding sessions, and a companion killed; then a simulator killed and started again
under running companions, and the leader's companion killed and started again. Every input
must be accounted for and none taken.
"""

from __future__ import annotations

import importlib.util
import random
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest

REPO = Path(__file__).resolve().parents[2]


def _bench() -> ModuleType:
    spec = importlib.util.spec_from_file_location("adversary", REPO / "bench" / "adversary.py")
    assert spec is not None and spec.loader is not None
    module = sys.modules.get(spec.name)
    if module is None:
        module = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = module  # dataclasses look their module up
        spec.loader.exec_module(module)
    return module


def test_every_insider_payload_kind_is_refused_by_the_judge() -> None:
    from usvlink.bus.codec import PayloadError, VesselState, decode_obstacles, decode_state
    from usvlink.companion.judge import Limits, Verdict, judge_report, judge_state

    bench = _bench()
    limits = Limits(max_state_age_s=0.25, max_report_age_s=0.5)
    rng = random.Random(5)
    s = VesselState(0, 500, 50.0, 10.0, 2.0, 63.0, 10.0, 0.1, 0.2, 0.0, 0.01)
    old = s._replace(seq=400, stamp_s=49.5)
    for kind in bench.INSIDER_KINDS:
        for _ in range(50):
            payload = bench.insider_payload(kind, s, old, rng)
            try:
                if kind.startswith("obstacle"):
                    r = decode_obstacles(payload)
                    verdict = judge_report(limits, r, bench.FLOODED, None, s.stamp_s)
                else:
                    st = decode_state(payload)
                    verdict = judge_state(limits, st, 0, s, s.stamp_s)
            except PayloadError:
                continue
            assert verdict != Verdict.OK, (kind, payload)


def test_no_kind_of_forged_datagram_gets_past_a_signing_parser() -> None:
    from pymavlink.dialects.v20 import ardupilotmega as mavlink2

    from usvlink.mavlink.codec import DatagramParser
    from usvlink.mavlink.signing import sign_outgoing

    bench = _bench()
    key = bytes(range(32))
    companion = mavlink2.MAVLink(None, srcSystem=255, srcComponent=191)  # as companions send
    sign_outgoing(companion, key, 0)
    captured = [
        bytes(companion.manual_control_encode(2, 0, 0, 500, 0, 0).pack(companion))
        for _ in range(20)
    ]
    parser = DatagramParser(key)
    for frame in captured:  # the real companion's frames, once: taken
        assert len(list(parser.parse(frame))) == 1
    pools = bench.mavlink_pools(2, (255, 191), captured, seed=3)
    assert set(pools) == set(bench.MAVLINK_KINDS)
    for kind, pool in pools.items():
        for datagram in pool:
            assert list(parser.parse(datagram)) == [], kind
    assert parser.stats.replays == len(captured)


@pytest.fixture(scope="module")
def campaign(tmp_path_factory: pytest.TempPathFactory, case2_path: Path) -> dict[str, Any]:
    bench = _bench()
    options = bench.Options(
        config=case2_path,
        out=tmp_path_factory.mktemp("campaign"),
        datagrams=30_000,
        payloads=6_000,
        mavlink_rate=15_000.0,
        zenoh_rate=2_000.0,
        duration_s=25.0,
        reboot_run_s=20.0,
    )
    result: dict[str, Any] = bench.run_campaign(options)
    return result


@pytest.mark.realtime
def test_every_mavlink_datagram_is_accounted_for_and_none_taken(campaign: dict[str, Any]) -> None:
    m = campaign["rows"]["mavlink"]
    assert m["sent"] == 30_000
    assert m["unaccounted"] == 0
    assert m["accepted_wrongly"] == 0
    reasons = m["by_reason"]
    # every kind reached its defence: forged signatures, unsigned commands, captured replays
    assert reasons["bad_signature"] > 0
    assert reasons["unsigned_refused"] > 0
    assert reasons["replays"] > 0
    assert reasons["unknown_ids"] > 0


@pytest.mark.realtime
def test_every_bad_payload_is_counted_and_no_forgery_gets_through(
    campaign: dict[str, Any],
) -> None:
    zi = campaign["rows"]["zenoh_insider"]
    assert zi["final_diagnostics"]
    assert zi["counted"] == zi["sent"] == 3_000
    assert zi["rejected"] == zi["sent"] and zi["accepted_wrongly"] == 0
    zf = campaign["rows"]["zenoh_forger"]
    assert zf["sent"] == 3_000 and zf["accepted_wrongly"] == 0
    for intruder in campaign["rows"]["intruder_sessions"].values():
        assert intruder["joined"] == 0


@pytest.mark.realtime
def test_no_crash_no_setpoint_loss_and_the_formation_holds(campaign: dict[str, Any]) -> None:
    assert campaign["crashes"]["simulator_exit"] == 0
    assert campaign["crashes"]["companion_exits_not_caused_by_us"] == 0
    # the one the campaign killed, and no other
    assert [e["returncode"] for e in campaign["crashes"]["companion_exits"]] == [-9]
    sp = campaign["setpoints"]
    assert sp["sent"] > 2_000 and sp["loss_fraction"] < 0.01
    assert campaign["constraints_held"] is True
    # the killed companion is said: the vessel was uncontrolled for a while
    assert campaign["all_vessels_controlled"] is False
    assert campaign["verdict"] == "held, with a vessel uncontrolled"


@pytest.mark.realtime
def test_after_a_simulator_restart_the_formation_reforms(campaign: dict[str, Any]) -> None:
    r = campaign["reboot"]
    assert r["companions_alive_after_reboot"] is True
    assert r["clock_restart_logged"] is True
    assert r["tracebacks_in_companion_logs"] == 0
    assert r["second_exit"] == 0
    assert r["constraints_held"] is True
