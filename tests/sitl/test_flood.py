"""A junk flood on a vessel's port does not starve its companion's setpoints (``sitl run``,
real UDP). A module of its own, so no other simulator of the endpoint tests runs beside it."""

from __future__ import annotations

import json
import os
import socket
import time
from pathlib import Path

import pytest
from mavhelpers import (
    FAST_RATES,
    SitlProcess,
    arm_manual,
    connect,
    free_port_block,
    heartbeat_from,
    odometry,
)

from sitl.synthetic import line_fleet_toml


@pytest.mark.realtime
def test_a_flood_does_not_starve_the_companions_setpoints(tmp_path: Path) -> None:
    """Junk floods a vessel's port while its controller sends setpoints at 200 Hz: at least 99 %
    of them arrive; senders of junk never become telemetry peers."""
    vessels = 2
    base = free_port_block(vessels)
    scenario = tmp_path / "line.toml"
    scenario.write_text(line_fleet_toml(vessels, base, "", FAST_RATES, params={"FS_GCS_ENABLE": 0}))
    sim = SitlProcess(scenario, tmp_path / "run")
    sent = flooded = 0
    try:
        controller = connect(base + 1, sysid=255, compid=191)  # as the vessel's companion
        heartbeat_from(controller, 2, timeout_s=60.0)
        arm_manual(controller, 2)
        junk_senders = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(20)]
        for s in junk_senders:
            s.bind(("127.0.0.2", 0))
            s.setblocking(False)
            s.sendto(b"\x00", ("127.0.0.1", base + 1))  # one byte: not a peer
        target = ("127.0.0.1", base + 1)
        payloads = [os.urandom(n) for n in (1, 9, 60, 280)]
        end = time.monotonic() + 2.0
        next_setpoint = time.monotonic()
        while time.monotonic() < end:
            if time.monotonic() >= next_setpoint:
                controller.mav.manual_control_send(2, 0, 0, 300, 0, 0)
                sent += 1
                next_setpoint += 0.005
            for p in payloads:
                try:
                    junk_senders[flooded % len(junk_senders)].sendto(p, target)
                    flooded += 1
                except BlockingIOError:
                    pass
        heard_by_junk = 0
        for s in junk_senders:
            try:
                while s.recv(2048):
                    heard_by_junk += 1
            except BlockingIOError:
                pass
            s.close()
        odometry(controller, 2)  # still streaming
    finally:
        rc, *_ = sim.stop()
    assert rc == 0
    assert flooded > 20_000 and sent > 350
    counters = json.loads((tmp_path / "run" / "summary.json").read_text())["autopilots"]["1"]
    print(f"setpoints {counters['counters']['setpoints']}/{sent} under {flooded} junk datagrams")
    assert counters["counters"]["setpoints"] >= 0.99 * sent, (counters, sent, flooded)
    assert heard_by_junk == 0
