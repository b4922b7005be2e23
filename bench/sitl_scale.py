"""How many vessels ``sitl run`` keeps in real time with 200 Hz controller telemetry.

    python bench/sitl_scale.py [--counts 16 32 48 64 80] [--seconds 10] [--repeats 3]

For each fleet size: a line fleet (sitl.synthetic) with 1 kHz physics and ODOMETRY at 200 Hz
on every companion endpoint runs in its own process; this process plays one companion per
vessel (heartbeat, arm, MANUAL, then MANUAL_CONTROL at 200 Hz) with raw UDP sockets and counts
the ODOMETRY frames each vessel sends back, reading only frame headers so that the load
generator stays cheap. Real time means: simulated time kept up with the wall clock (ratio >=
0.99, no lag events) and every vessel's ODOMETRY arrived within 2 % of 200 Hz of wall time.
Each size runs ``--repeats`` times; a size counts as real time only if every repeat was.
CPU is the simulator process's user+system time over the measured window, in % of one core.
The target (issue #13) is 64 vessels, three runs out of three.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import selectors
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from pymavlink.dialects.v20 import ardupilotmega as mav2  # noqa: E402

from sitl.synthetic import GCS_ONLY_PARAMS, free_port_block, line_fleet_toml  # noqa: E402

ODOMETRY_ID = mav2.MAVLINK_MSG_ID_ODOMETRY
HEARTBEAT_ID = mav2.MAVLINK_MSG_ID_HEARTBEAT
RATE_HZ = 200.0
RATE_TOLERANCE = 0.02  # ODOMETRY within 2 % of its rate
TARGET_VESSELS = 64


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def frame_msgid(frame: bytes) -> int:
    if len(frame) >= 10 and frame[0] == 0xFD:
        return frame[7] | (frame[8] << 8) | (frame[9] << 16)
    return -1


def run_one(n: int, seconds: float, tmp: Path) -> dict[str, float]:
    base = free_port_block(n)
    tmp.mkdir(parents=True, exist_ok=True)
    scenario = tmp / f"line{n}.toml"
    scenario.write_text(
        line_fleet_toml(
            n,
            base,
            "",
            {"ODOMETRY": RATE_HZ},
            duration_s=3600.0,
            params={**GCS_ONLY_PARAMS, "FS_GCS_ENABLE": 0},
        )
    )
    out = tmp / f"run{n}"
    prefix = os.environ.get("SITL_SCALE_PREFIX", "").split()  # e.g. a profiler
    proc = subprocess.Popen(
        [*prefix, sys.executable, "-m", "sitl", "run", str(scenario), "--out", str(out)],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    sel = selectors.DefaultSelector()
    socks = []
    packers = []
    for k in range(n):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 21)
        s.connect(("127.0.0.1", base + k))
        s.setblocking(False)
        sel.register(s, selectors.EVENT_READ, k)
        socks.append(s)
        packers.append(mav2.MAVLink(None, srcSystem=k + 1, srcComponent=191))
    try:
        # wait for every autopilot to answer (the first start may compile the physics kernel)
        heard = [False] * n
        deadline = time.monotonic() + 120.0
        next_beat = 0.0
        while not all(heard) and time.monotonic() < deadline and proc.poll() is None:
            if time.monotonic() >= next_beat:  # 5 Hz: the streams already up wake select()
                next_beat = time.monotonic() + 0.2
                for k, s in enumerate(socks):
                    with contextlib.suppress(ConnectionRefusedError):  # not bound yet
                        s.send(packers[k].heartbeat_encode(18, 8, 0, 0, 0).pack(packers[k]))
            for key, _ in sel.select(0.2):
                try:
                    while True:
                        if frame_msgid(key.fileobj.recv(65535)) == HEARTBEAT_ID:  # type: ignore[union-attr]
                            heard[key.data] = True
                except (BlockingIOError, ConnectionRefusedError):
                    pass
        if not all(heard):
            proc.kill()
            raise RuntimeError(
                f"{heard.count(False)} autopilots did not answer: {proc.communicate()[1][-2000:]}"
            )
        for k, s in enumerate(socks):
            p = packers[k]
            s.send(p.command_long_encode(k + 1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(p))
            s.send(p.command_long_encode(k + 1, 1, 176, 0, 1, 0, 0, 0, 0, 0, 0).pack(p))
        setpoints = [
            p.manual_control_encode(k + 1, 0, 0, 200, 0, 0).pack(p) for k, p in enumerate(packers)
        ]
        counts = [0] * n
        first_usec: list[int | None] = [None] * n
        last_usec = [0] * n
        warm_until = time.monotonic() + 1.0
        t_start = cpu0 = None
        period = 1.0 / RATE_HZ
        next_send = time.monotonic()
        end = warm_until + seconds
        while True:
            now = time.monotonic()
            if now >= end:
                break
            if t_start is None and now >= warm_until:
                t_start = now
                cpu0 = cpu_seconds(proc.pid)
                counts = [0] * n
                first_usec = [None] * n
            if now >= next_send:
                for s, frame in zip(socks, setpoints, strict=True):
                    s.send(frame)
                next_send += period
            for key, _ in sel.select(max(0.0, min(next_send, end) - time.monotonic())):
                k = key.data
                try:
                    while True:
                        frame = key.fileobj.recv(65535)  # type: ignore[union-attr]
                        if frame_msgid(frame) == ODOMETRY_ID and t_start is not None:
                            usec = struct.unpack_from("<Q", frame, 10)[0]
                            counts[k] += 1
                            if first_usec[k] is None:
                                first_usec[k] = usec
                            last_usec[k] = usec
                except (BlockingIOError, ConnectionRefusedError):
                    pass
        wall = time.monotonic() - (t_start or warm_until)
        cpu = cpu_seconds(proc.pid) - (cpu0 or 0.0)
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
        for s in socks:
            s.close()
    summary = json.loads((out / "summary.json").read_text())
    sim_span = [
        (last - first) * 1e-6
        for first, last in zip(first_usec, last_usec, strict=True)
        if first is not None
    ]
    rates = [c / wall for c in counts]
    return {
        "vessels": n,
        "sim_per_wall": min(sim_span) / wall if sim_span else 0.0,
        "odometry_hz_min": min(rates),
        "odometry_hz_mean": sum(rates) / n,
        "cpu_percent": 100.0 * cpu / wall,
        "lag_events": float(summary["wall_clock"]["lag_events"]),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--counts", type=int, nargs="+", default=[16, 32, 48, 64, 80])
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    print(
        f"machine {platform.node()}, {os.cpu_count()} cores, Python {platform.python_version()}; "
        f"physics 1 kHz; ODOMETRY {RATE_HZ:.0f} Hz per vessel; "
        f"MANUAL_CONTROL {RATE_HZ:.0f} Hz per vessel; {args.seconds:g} s per run, "
        f"{args.repeats} runs per size"
    )
    print(
        f"{'vessels':>7} {'run':>3} {'sim/wall':>8} {'odom min Hz':>11} {'odom mean Hz':>12} "
        f"{'sitl CPU %':>10} {'lag events':>10} {'real time':>9}"
    )
    best = 0
    with tempfile.TemporaryDirectory() as tmpdir:
        for n in args.counts:
            passed = 0
            for run in range(1, args.repeats + 1):
                r = run_one(n, args.seconds, Path(tmpdir) / f"{n}-{run}")
                ok = (
                    r["sim_per_wall"] >= 0.99
                    and r["odometry_hz_min"] >= (1.0 - RATE_TOLERANCE) * RATE_HZ
                    and r["lag_events"] == 0
                )
                passed += ok
                print(
                    f"{n:>7} {run:>3} {r['sim_per_wall']:>8.3f} {r['odometry_hz_min']:>11.1f} "
                    f"{r['odometry_hz_mean']:>12.1f} {r['cpu_percent']:>10.1f} "
                    f"{r['lag_events']:>10.0f} {'yes' if ok else 'NO':>9}",
                    flush=True,
                )
            print(f"{n:>7} real time in {passed}/{args.repeats} runs", flush=True)
            if passed == args.repeats:
                best = max(best, n)
    print(
        f"largest fleet in real time in every run: {best} vessels (target >= {TARGET_VESSELS}): "
        f"{'met' if best >= TARGET_VESSELS else 'NOT met'}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
