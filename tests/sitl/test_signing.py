"""MAVLink 2 signing against ``sitl run --sign``, with pymavlink's own signing as the GCS.

Keys are made for the run (mode 0600); a GCS with the vessel's key commands it, one without it
(or with another key, or replaying a signed frame) is refused and counted; the autopilot signs
its telemetry.
"""

from __future__ import annotations

import json
import stat
from pathlib import Path
from typing import Any

import pytest
from mavhelpers import (
    SitlProcess,
    drain,
    free_port_block,
    heartbeat_from,
    mavproxy_tool,
    pair_fleet_run,
    spawn_mavproxy,
    until,
    wait_for,
)
from pymavlink import mavutil

from sitl.synthetic import line_fleet_toml
from usvlink.mavlink.link import open_mavlink2
from usvlink.mavlink.signing import accept_unsigned, key_from_passphrase, load_key, write_key

#: networked runs paced by the wall clock
pytestmark = pytest.mark.realtime
MAV = mavutil.mavlink


def gcs_link(port: int, key: bytes | None, compid: int = 190, link_id: int = 1) -> Any:
    """A pymavlink GCS speaking MAVLink 2 from its first frame, signing with ``key``."""
    conn = open_mavlink2(f"udpout:127.0.0.1:{port}", 255, compid)
    if key is not None:
        conn.setup_signing(key, sign_outgoing=True, allow_unsigned_callback=accept_unsigned,
                           link_id=link_id)  # fmt: skip
    conn.mav.heartbeat_send(MAV.MAV_TYPE_GCS, MAV.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    return conn


def arm_ack(conn: Any, sysid: int, timeout_s: float = 1.5) -> Any:
    conn.mav.command_long_send(sysid, 1, MAV.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    return wait_for(
        conn, lambda m: m.get_type() == "COMMAND_ACK" and m.get_srcSystem() == sysid, timeout_s
    )


def test_signed_commands_only(tmp_path: Path) -> None:
    vessels = 2
    base = free_port_block(vessels)
    scenario = tmp_path / "line.toml"
    scenario.write_text(line_fleet_toml(vessels, base, "", {"ODOMETRY": 50.0}))
    out = tmp_path / "run"
    sim = SitlProcess(scenario, out, "--sign")
    try:
        until(lambda: (out / "keys" / "vessel-1.key").exists(), 60.0, "the run's keys")
        key_file = out / "keys" / "vessel-1.key"
        assert stat.S_IMODE(key_file.stat().st_mode) == 0o600
        key = load_key(key_file)

        gcs = gcs_link(base + 1, key)
        hb = heartbeat_from(gcs, 2, timeout_s=60.0)
        assert hb.get_signed()  # the autopilot signs what it sends
        assert arm_ack(gcs, 2).result == MAV.MAV_RESULT_ACCEPTED

        stranger = gcs_link(base + 1, None, compid=191)  # unsigned
        with pytest.raises(AssertionError):
            arm_ack(stranger, 2)
        impostor = gcs_link(base + 1, bytes(32), compid=192, link_id=7)  # wrong key
        with pytest.raises(AssertionError):
            arm_ack(impostor, 2)

        # a replay: the GCS's own signed DISARM, captured and sent again later; first what
        # piled up on the GCS while the others tried (a full buffer would drop the ACK)
        drain(gcs)
        msg = gcs.mav.command_long_encode(
            2, 1, MAV.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 0, 0, 0, 0, 0
        )
        frame = msg.pack(gcs.mav)
        gcs.write(frame)
        wait_for(gcs, lambda m: m.get_type() == "COMMAND_ACK" and m.result == 0, 2.0)
        assert arm_ack(gcs, 2).result == MAV.MAV_RESULT_ACCEPTED  # armed again
        gcs.write(frame)  # the captured DISARM again
        heartbeat_from(gcs, 2, when=lambda m: bool(m.base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED))
        with pytest.raises(AssertionError):
            wait_for(gcs, lambda m: m.get_type() == "COMMAND_ACK" and m.command == 400, 1.0)
    finally:
        rc, *_ = sim.stop()
    assert rc == 0
    summary = json.loads((out / "summary.json").read_text())
    signing = summary["autopilots"]["1"]["signing"]
    assert signing["good"] >= 3
    assert signing["unsigned_refused"] >= 2  # the stranger's COMMAND_LONG and HEARTBEAT
    assert signing["bad"] >= 2  # the impostor's frames and the replay
    assert signing["replays"] >= 1
    assert summary["autopilots"]["1"]["counters"]["arm_changes"] == 3


def test_a_signed_fleet_keeps_its_formation(tmp_path: Path) -> None:
    """``sitl fleet --sign``: keys made for the run, the companions sign every setpoint."""
    s = pair_fleet_run(tmp_path, "--sign")
    assert s["constraints_held"] is True and s["all_vessels_controlled"] is True
    follower = s["autopilots"]["1"]
    assert follower["signing"]["good"] > 1000  # every setpoint, signed
    assert follower["signing"]["unsigned_refused"] == 0
    assert follower["counters"]["setpoints"] > 1000
    assert s["controllers"]["1"]["link"] == "OK"


@pytest.mark.parametrize("with_key", [True, False], ids=["with the key", "without it"])
def test_mavproxy_signing(tmp_path: Path, with_key: bool) -> None:
    """MAVProxy 1.8 with the fleet's passphrase (``~/.mavproxy/signing.keys``) arms a vessel;
    the same MAVProxy without it is refused, and the refusal counted."""
    mavproxy = mavproxy_tool()
    pexpect = pytest.importorskip("pexpect")
    base = free_port_block(2)
    key = key_from_passphrase("fleet-secret")
    for vid in (0, 1):
        write_key(tmp_path / "keys" / f"vessel-{vid}.key", key)
    scenario = tmp_path / "line.toml"
    text = line_fleet_toml(2, base, "", {"ODOMETRY": 10.0}, params={"FS_GCS_ENABLE": 0})
    scenario.write_text(text.replace("[mavlink]\n", '[mavlink]\nsigning_key_dir = "keys"\n', 1))
    home = tmp_path / "home"
    (home / ".mavproxy").mkdir(parents=True)
    if with_key:
        (home / ".mavproxy" / "signing.keys").write_text(f"127.0.0.1:{base + 1} fleet-secret\n")
    sim = SitlProcess(scenario, tmp_path / "run")
    child = None
    try:
        until(lambda: (tmp_path / "run" / "vessel-1.tlog").exists(), 60.0, "the simulator up")
        child = spawn_mavproxy(mavproxy, base + 1, 2, home, tmp_path, "--nowait")
        child.expect("MAV>")
        child.sendline("arm throttle")
        accepted = child.expect(["COMPONENT_ARM_DISARM: ACCEPTED", pexpect.TIMEOUT], timeout=8)
        assert (accepted == 0) is with_key
    finally:
        if child is not None:
            child.close(force=True)
        rc, *_ = sim.stop()
    assert rc == 0
    auto = json.loads((tmp_path / "run" / "summary.json").read_text())["autopilots"]["1"]
    if with_key:
        assert auto["counters"]["arm_changes"] == 1 and auto["signing"]["good"] >= 1
    else:
        assert "arm_changes" not in auto["counters"]
        assert auto["signing"]["unsigned_refused"] >= 1


def test_signing_timestamps_follow_the_clock_so_a_fresh_receiver_takes_them() -> None:
    """pymavlink adds one tick (10 us) per frame: a link that sends 300 frames a second falls
    a minute behind within about a minute, and a receiver that starts afresh (a restarted
    companion) refuses it as a new stream over a minute old. Found by bench/adversary.py: the
    restarted companion of a signed fleet never took its telemetry again."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink2

    from usvlink.mavlink.codec import DatagramParser
    from usvlink.mavlink.signing import (
        TICKS_PER_S,
        advance_signing_clock,
        sign_outgoing,
        signing_timestamp,
    )

    key = bytes(range(32))
    sender = mavlink2.MAVLink(None, srcSystem=2, srcComponent=1)
    sign_outgoing(sender, key, 0)
    sender.signing.timestamp -= 90 * TICKS_PER_S  # ninety seconds of one tick per frame

    def fresh_receiver() -> Any:
        receiver = mavlink2.MAVLink(None, srcSystem=2, srcComponent=191)
        sign_outgoing(receiver, key, 0)  # its own timestamp: now
        receiver.robust_parsing = True
        return receiver

    def heartbeat() -> bytes:
        return bytes(sender.heartbeat_encode(10, 3, 0, 0, 0).pack(sender))

    def types(messages: list[Any] | None) -> list[str]:
        return [m.get_type() for m in messages or []]

    assert "HEARTBEAT" not in types(fresh_receiver().parse_buffer(heartbeat()))
    advance_signing_clock(sender)
    assert abs(sender.signing.timestamp - signing_timestamp()) < TICKS_PER_S
    assert types(fresh_receiver().parse_buffer(heartbeat())) == ["HEARTBEAT"]
    # the simulated autopilot keeps its links' timestamps on the clock (as ArduPilot on GPS
    # time); a verifying parser with the key agrees
    parser = DatagramParser(key)
    assert [m.get_type() for m in parser.parse(heartbeat())] == ["HEARTBEAT"]
