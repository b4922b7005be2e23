"""Telemetry-to-setpoint loop latency of the paper fleet, against a bare pymavlink echo.

    python bench/loop_latency.py [--duration 200] [--floor-seconds 30]

The simulator notes the wall time each ODOMETRY frame leaves for a vessel's companion; each
setpoint names the sample it answers (MANUAL_CONTROL.aux1, see usvlink.mavlink.codec.latency_tag)
and the simulator notes when it is applied. Run 1 is ``sitl fleet --headless`` on the 4-vessel
paper scenario with the real companions (MAVLink + Zenoh + the controller at 200 Hz); run 2 is
``sitl run`` with one bare pymavlink process per vessel that answers every ODOMETRY at once
with a MANUAL_CONTROL (no controller, no Zenoh): the floor. Also prints the CPU time of run 1
(simulator and every companion), in % of one core.
"""

from __future__ import annotations

import argparse
import json
import resource
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def echo(port: int, sysid: int) -> None:
    """The floor: answer every ODOMETRY with a tagged MANUAL_CONTROL, nothing else."""
    from usvlink.mavlink.codec import MAV, latency_tag
    from usvlink.mavlink.link import open_mavlink2

    stop: list[int] = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    conn = open_mavlink2(f"udpout:127.0.0.1:{port}", sysid, 191)
    next_setup = 0.0
    armed = False
    while not stop:
        now = time.monotonic()
        if now >= next_setup:
            next_setup = now + 0.5
            conn.mav.heartbeat_send(
                MAV.MAV_TYPE_ONBOARD_CONTROLLER, MAV.MAV_AUTOPILOT_INVALID, 0, 0, 0
            )
            conn.mav.command_long_send(
                sysid,
                1,
                MAV.MAV_CMD_SET_MESSAGE_INTERVAL,
                0,
                MAV.MAVLINK_MSG_ID_ODOMETRY,
                5000,
                0,
                0,
                0,
                0,
                0,
            )
            if not armed:
                conn.mav.command_long_send(sysid, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
                conn.mav.command_long_send(sysid, 1, 176, 0, 1, 0, 0, 0, 0, 0, 0)
        msg = conn.recv_match(blocking=True, timeout=0.05)
        if msg is None:
            continue
        kind = msg.get_type()
        if kind == "HEARTBEAT" and msg.get_srcComponent() == 1:
            armed = bool(msg.base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED) and msg.custom_mode == 0
        elif kind == "ODOMETRY":
            tag = latency_tag(msg.time_usec * 1e-6)
            conn.mav.manual_control_send(sysid, 0, 0, 0, 0, 0, 0, 0, 0, 0, tag)


def ports_config(path: Path, base: int) -> str:
    from sitl.synthetic import with_ports

    return with_ports(path.read_text(), base).replace(
        f'gcs_output = "127.0.0.1:{base + 4}"', 'gcs_output = ""'
    )


def latency_row(summary: dict, vessels: list[str]) -> tuple[float, float]:
    lat = summary["wall_clock"]["loop_latency"]
    p50 = max(lat[v]["p50_ms"] for v in vessels)
    p99 = max(lat[v]["p99_ms"] for v in vessels)
    return p50, p99


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default=str(ROOT / "configs" / "paper_case2.toml"))
    parser.add_argument("--duration", type=float, default=200.0)
    parser.add_argument("--floor-seconds", type=float, default=30.0)
    parser.add_argument(
        "--echo", nargs=2, type=int, metavar=("PORT", "SYSID"), help=argparse.SUPPRESS
    )
    args = parser.parse_args()
    if args.echo:
        echo(*args.echo)
        return 0
    from sitl.synthetic import free_port_block

    with tempfile.TemporaryDirectory() as tmpdir:
        tmp = Path(tmpdir)
        # run 1: the real fleet
        base = free_port_block(7)
        cfg = tmp / "fleet.toml"
        cfg.write_text(ports_config(Path(args.config), base))
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.monotonic()
        subprocess.run(
            [
                sys.executable,
                "-m",
                "sitl",
                "fleet",
                str(cfg),
                "--headless",
                "--duration",
                str(args.duration),
                "--out",
                str(tmp / "fleet"),
            ],
            cwd=ROOT,
            check=True,
            capture_output=True,
        )
        wall = time.monotonic() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
        fleet = json.loads((tmp / "fleet" / "summary.json").read_text())
        followers = [k for k, v in fleet["controllers"].items() if v.get("role") == "follower"]

        # run 2: the floor, same simulator, bare echo companions
        base = free_port_block(7)
        cfg2 = tmp / "floor.toml"
        cfg2.write_text(ports_config(Path(args.config), base))
        sim = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "sitl",
                "run",
                str(cfg2),
                "--duration",
                "3600",
                "--out",
                str(tmp / "floor"),
            ],
            cwd=ROOT,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        echoes = [
            subprocess.Popen(
                [sys.executable, __file__, "--echo", str(base + int(v)), str(int(v) + 1)]
            )
            for v in followers
        ]
        time.sleep(args.floor_seconds + 5.0)
        for p in echoes:
            p.send_signal(signal.SIGINT)
        for p in echoes:
            p.wait(timeout=10)
        sim.send_signal(signal.SIGINT)
        sim.wait(timeout=30)
        floor = json.loads((tmp / "floor" / "summary.json").read_text())

    f50, f99 = latency_row(fleet, followers)
    b50, b99 = latency_row(floor, followers)
    n_fleet = sum(fleet["wall_clock"]["loop_latency"][v]["samples"] for v in followers)
    n_floor = sum(floor["wall_clock"]["loop_latency"][v]["samples"] for v in followers)
    print(
        f"paper fleet: {len(fleet['controllers'])} vessels, controller "
        f"{fleet['control_rate_hz']:.0f} Hz, {args.duration:.0f} s simulated in {wall:.0f} s wall"
    )
    print("telemetry emitted -> setpoint applied, worst follower [ms]:")
    print(f"{'':<28}{'p50':>8}{'p99':>8}{'samples':>10}")
    print(f"{'usvlink companions':<28}{f50:>8.3f}{f99:>8.3f}{n_fleet:>10}")
    print(f"{'bare pymavlink echo (floor)':<28}{b50:>8.3f}{b99:>8.3f}{n_floor:>10}")
    print(f"p99 ratio: {f99 / b99:.2f}x the floor (target <= 3x)")
    print(
        f"CPU of the fleet run (simulator + {len(fleet['controllers'])} companions): "
        f"{cpu:.1f} s = {100 * cpu / wall:.0f} % of one core over {wall:.0f} s"
    )
    lags = fleet["wall_clock"]["lag_events"]
    print(f"constraints held: {fleet['constraints_held']}; lag events: {lags}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
