"""Helpers for tests that talk to a real ``sitl run`` process over UDP with pymavlink."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from pymavlink import mavutil

from sitl.synthetic import free_port_block

__all__ = ["free_port_block"]

ROOT = Path(__file__).resolve().parent.parent


def until(check: Callable[[], bool], timeout_s: float, what: str) -> None:
    """Wait for a condition with a deadline."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if check():
            return
        time.sleep(0.05)
    raise AssertionError(f"not within {timeout_s} s: {what}")


def connect(port: int, sysid: int = 255, compid: int = 190) -> Any:
    """A pymavlink connection that sends to an autopilot endpoint (and hears its replies)."""
    conn = mavutil.mavlink_connection(
        f"udpout:127.0.0.1:{port}", source_system=sysid, source_component=compid
    )
    gcs_heartbeat(conn)
    return conn


def gcs_heartbeat(conn: Any) -> None:
    conn.mav.heartbeat_send(
        mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0
    )


def wait_for(
    conn: Any,
    predicate: Callable[[Any], bool],
    timeout_s: float,
    what: str = "message",
    beat: bool = True,
) -> Any:
    """Read until a message satisfies ``predicate``; fail after ``timeout_s``.

    Sends a GCS heartbeat every half second meanwhile, as a ground station does, so an
    autopilot that started after us still learns where to send; ``beat=False`` listens only
    (a heartbeat from a GCS id keeps the autopilot's GCS failsafe away).
    """
    deadline = time.monotonic() + timeout_s
    next_beat = 0.0
    while time.monotonic() < deadline:
        if beat and time.monotonic() >= next_beat:
            gcs_heartbeat(conn)
            next_beat = time.monotonic() + 0.5
        msg = conn.recv_match(
            blocking=True, timeout=min(0.2, max(deadline - time.monotonic(), 0.01))
        )
        if msg is not None and msg.get_type() != "BAD_DATA" and predicate(msg):
            return msg
    raise AssertionError(f"no {what} within {timeout_s} s")


def drain(conn: Any, max_messages: int = 100_000) -> int:
    """Read what has piled up on ``conn`` (without waiting); how many messages. A connection
    left unread fills its socket's receive buffer, and the kernel then drops what comes next,
    replies included."""
    for n in range(max_messages):
        if conn.recv_match(blocking=False) is None:
            return n
    return max_messages


def heartbeat_from(
    conn: Any, sysid: int, timeout_s: float = 5.0, when: Callable[[Any], bool] = lambda m: True
) -> Any:
    return wait_for(
        conn,
        lambda m: m.get_type() == "HEARTBEAT" and m.get_srcSystem() == sysid and when(m),
        timeout_s,
        f"HEARTBEAT from sysid {sysid}",
    )


def command(
    conn: Any, sysid: int, cmd: int, *params: float, timeout_s: float = 3.0, attempts: int = 1
) -> Any:
    """COMMAND_LONG, then its COMMAND_ACK within ``timeout_s``. With ``attempts`` > 1 the
    command is sent again, its confirmation count raised, when a share of the time passes
    without an answer, as QGroundControl and MAVProxy resend one: over UDP either datagram may
    be dropped from a full receive buffer (the fleet GCS link carries every vessel's streams
    into one Python reader)."""
    p = list(params) + [0.0] * (7 - len(params))
    for confirmation in range(attempts):
        conn.mav.command_long_send(sysid, 1, cmd, confirmation, *p)
        try:
            return wait_for(
                conn,
                lambda m: (
                    m.get_type() == "COMMAND_ACK"
                    and m.command == cmd
                    and m.get_srcSystem() == sysid
                ),
                timeout_s / attempts,
                f"COMMAND_ACK for {cmd}",
            )
        except AssertionError:
            if confirmation == attempts - 1:
                raise
    raise AssertionError("attempts must be at least 1")


class SitlProcess:
    """``python -m sitl run`` on a scenario file, stopped with SIGINT."""

    def __init__(self, scenario: Path, out: Path, *extra: str) -> None:
        self.out = out
        env = dict(os.environ)
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "sitl", "run", str(scenario), "--out", str(out), *extra],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
            cwd=ROOT,
        )

    def stop(
        self, sig: int = signal.SIGINT, timeout_s: float = 10.0
    ) -> tuple[int, float, str, str]:
        start = time.monotonic()
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            out, err = self.proc.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            out, err = self.proc.communicate()
        return self.proc.returncode, time.monotonic() - start, out, err


def pair_fleet_run(tmp_path: Path, *flags: str, seconds: float = 8.0) -> dict[str, Any]:
    """``sitl fleet --headless --lockstep`` on the paper's pair for ``seconds``; its summary."""
    import json

    from sitl.synthetic import pair_toml

    base = free_port_block(3)
    config = tmp_path / "pair.toml"
    config.write_text(pair_toml(base, base + 2))
    out = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, "-m", "sitl", "fleet", str(config), "--headless", *flags,
         "--duration", str(seconds), "--lockstep", "--out", str(out)],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    summary: dict[str, Any] = json.loads((out / "summary.json").read_text())
    return summary


def mavproxy_tool() -> str:
    """The MAVProxy installed beside this interpreter; the test is skipped without it."""
    import shutil

    import pytest

    pytest.importorskip("pexpect")
    tool = shutil.which("mavproxy.py", path=str(Path(sys.executable).parent))
    if tool is None:
        pytest.skip("MAVProxy is not installed (pip install -e '.[test]')")
    return tool


def spawn_mavproxy(tool: str, port: int, sysid: int, home: Path, cwd: Path, *extra: str) -> Any:
    """MAVProxy in a pseudo-terminal on a vessel's own port, talking to ``sysid``, with its
    own HOME (its settings and keys) and working directory (where it writes way.txt)."""
    import pexpect

    return pexpect.spawn(
        tool,
        [f"--master=udpout:127.0.0.1:{port}", "--mav20", f"--target-system={sysid}", *extra],
        env={**os.environ, "HOME": str(home), "TERM": "dumb"},
        cwd=str(cwd),
        encoding="utf-8",
        timeout=30,
    )


#: Telemetry rates of the endpoint tests: ODOMETRY at 200 Hz, the rest ArduPilot-like.
FAST_RATES = {
    "HEARTBEAT": 2.0,
    "SYS_STATUS": 2.0,
    "GLOBAL_POSITION_INT": 20.0,
    "LOCAL_POSITION_NED": 25.0,
    "ATTITUDE": 50.0,
    "ODOMETRY": 200.0,
    "VFR_HUD": 5.0,
    "HOME_POSITION": 1.0,
    "GPS_GLOBAL_ORIGIN": 1.0,
    "SYSTEM_TIME": 2.0,
}


def arm_manual(conn: Any, sysid: int) -> None:
    assert (
        command(conn, sysid, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1).result
        == mavutil.mavlink.MAV_RESULT_ACCEPTED
    )
    ack = command(
        conn,
        sysid,
        mavutil.mavlink.MAV_CMD_DO_SET_MODE,
        mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
        0,
    )
    assert ack.result == mavutil.mavlink.MAV_RESULT_ACCEPTED


def odometry(conn: Any, sysid: int) -> Any:
    return wait_for(
        conn, lambda m: m.get_type() == "ODOMETRY" and m.get_srcSystem() == sysid, 2.0, "ODOMETRY"
    )


def kill_companion_in_formation(
    fleet: subprocess.Popen[str], config: Path, zenoh_port: int, vessel_id: int
) -> str:
    """Once vessel ``vessel_id``'s companion reports 3 s into the formation (its diagnostics on
    the fleet's router at ``zenoh_port``), ``kill -9`` it; wait for the fleet's end and return
    its stderr (the fleet is killed if it does not end)."""
    from usvlink.bus import keys
    from usvlink.bus.codec import decode_diag
    from usvlink.bus.session import BusConfig, open_session

    session = open_session(BusConfig(connect=(f"tcp/127.0.0.1:{zenoh_port}",)))
    started: list[float] = []

    def on_diag(sample: Any) -> None:
        d = decode_diag(sample.payload.to_bytes())
        if d.get("started"):
            started.append(d["t_s"])

    sub = session.declare_subscriber(keys.diag(vessel_id), on_diag)
    try:
        until(lambda: bool(started) and started[-1] > 3.0, 90.0, f"vessel {vessel_id} started")
        pids = subprocess.run(
            ["pgrep", "-f", f"{config} --vessel {vessel_id}"],
            capture_output=True, text=True, check=True,
        ).stdout.split()  # fmt: skip
        assert len(pids) == 1
        os.kill(int(pids[0]), signal.SIGKILL)
        _, err = fleet.communicate(timeout=120)
    finally:
        sub.undeclare()
        session.close()
        if fleet.poll() is None:
            fleet.kill()
    return err


def fleet_with_a_killed_companion(
    tmp_path: Path,
    source: Path,
    vessel_id: int,
    seconds: float,
    *flags: str,
    more: str = "",
    restart: bool = True,
) -> tuple[Path, Path, str]:
    """``sitl fleet --headless`` of ``source`` (with the TOML ``more`` after it) for
    ``seconds`` (and ``flags``), its companions restarted when they exit (unless not
    ``restart``); vessel ``vessel_id``'s is killed with SIGKILL 3 s into the formation. The
    fleet must end by itself with 0: (the config run, its run directory, the fleet's
    stderr)."""
    from sitl.synthetic import with_ports

    base = free_port_block(7)
    config = tmp_path / source.name
    text = with_ports(source.read_text(), base)
    if restart:
        text = text.replace("[sim]\n", "[sim]\nrestart_companions = true\n", 1)
    config.write_text(text + more)
    out = tmp_path / "run"
    fleet = subprocess.Popen(
        [sys.executable, "-m", "sitl", "fleet", str(config), "--headless", "--duration",
         str(seconds), *flags, "--out", str(out)],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    err = kill_companion_in_formation(fleet, config, base + 5, vessel_id)
    assert fleet.returncode == 0, err
    return config, out, err
