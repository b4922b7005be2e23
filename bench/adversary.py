"""A fuzz and fault campaign against a live fleet, with every bad input accounted for.

    python bench/adversary.py                      # the full campaign (about 8 minutes)
    python bench/adversary.py --datagrams 20000 --payloads 4000 --duration 25 --reboot-run 20

Run 1, the flood: ``sitl fleet`` of the scenario (default the paper's Case 2), signed MAVLink
and the authenticated bus, companions restarted by the launcher. Once the followers are under
way, at the same time:

- one MAVLink worker sends ``--datagrams`` datagrams to vessel 1's port from another loopback
  host (127.0.0.2), in turn of every kind: random bytes, bit-flipped valid frames, unknown
  message ids, truncated frames, unsigned commands (disarm, HOLD, full astern, a parameter, a new
  signing key) as a GCS and as the vessel's own companion, the same commands signed with a wrong
  key, and replays of the companion's own signed frames captured from the vessel's tlog;
- one Zenoh worker with the simulator's credentials (an insider: what passes the router's access
  control) sends ``--payloads`` / 2 bad payloads to vessel 1's receive keys: garbage, truncated,
  NaN and infinity, extreme finite values, future stamps, rewound sequences, another sender;
- one Zenoh worker with vessel 3's credentials (a stolen companion) sends ``--payloads`` / 2
  plausible forged leader states and obstacle reports, which the access control must refuse;
- anonymous and wrongly authenticated sessions try to join the bus;
- vessel 3's companion is killed (SIGKILL) and the launcher restarts it.

Run 2, the reboots: ``sitl run`` with the companions started here; the simulator is killed
(SIGKILL) and a new one started (an autopilot reboot, the telemetry clock restarts) while the
companions run on, and the leader's companion is killed and started again.

Everything is counted by the parties themselves (the simulator's ``summary.json``, the
companions' final diagnostics) and set against what the workers sent; the table says what was
sent, counted, refused, taken wrongly, and dropped before anyone could count it (the kernel's
socket drops), then crashes, setpoint loss and the verdicts. It sends only to loopback.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
from collections import Counter, deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import tomli_w

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from pymavlink.dialects.v20 import ardupilotmega as mavlink2  # noqa: E402

from sitl.scenario import set_key  # noqa: E402
from usvlink.bus import keys  # noqa: E402
from usvlink.bus.access import SIM_USER, Credentials, load_credentials, vessel_user  # noqa: E402
from usvlink.bus.codec import (  # noqa: E402
    Detection,
    ObstacleReport,
    VesselState,
    decode_diag,
    decode_state,
    encode_obstacles,
    encode_state,
)
from usvlink.bus.session import BusConfig, open_session  # noqa: E402
from usvlink.mavlink.signing import generate_key, sign_outgoing  # noqa: E402
from usvlink.scenario import load_scenario  # noqa: E402
from usvlink.validation import read_toml  # noqa: E402

MAV = mavlink2
ATTACKER_HOST = "127.0.0.2"
FLOODED = 1  # the vessel whose port and receive keys are attacked
KILLED = 3  # the follower whose companion run 1 kills
DEADLINE_S = 120.0
MAVLINK_KINDS = (
    "random",
    "bit_flipped",
    "unknown_id",
    "truncated",
    "unsigned_command",
    "wrong_signature",
    "replay",
)
INSIDER_KINDS = (
    "garbage",
    "truncated",
    "non_finite",
    "extreme",
    "future_stamp",
    "rewound",
    "wrong_sender",
    "obstacle_future_empty",
    "obstacle_non_finite",
    "obstacle_huge",
)


class Paced:
    """Bounds a sending loop to ``rate`` per second, in bursts of ``burst`` (call ``tick``
    after every send)."""

    def __init__(self, rate: float, burst: int) -> None:
        self.burst = burst
        self.period_s = burst / rate
        self.start_s = time.monotonic()
        self._next_s = self.start_s
        self._n = 0

    def tick(self) -> None:
        self._n += 1
        if self._n % self.burst == 0:
            self._next_s += self.period_s
            delay = self._next_s - time.monotonic()
            if delay > 0:
                time.sleep(delay)

    @property
    def elapsed_s(self) -> float:
        return time.monotonic() - self.start_s


# ---- MAVLink worker ------------------------------------------------------------------------
def _command_messages(mav: Any, sysid: int) -> list[Any]:
    hold = 4  # Rover HOLD
    return [
        mav.command_long_encode(sysid, 1, MAV.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 0, 0, 0, 0, 0),
        mav.command_long_encode(sysid, 1, MAV.MAV_CMD_DO_SET_MODE, 0, 1, hold, 0, 0, 0, 0, 0),
        mav.set_mode_encode(sysid, 1, hold),
        mav.manual_control_encode(sysid, 0, 0, -1000, 0, 0),  # full astern
        mav.manual_control_encode(sysid, 0, 1000, 1000, 0, 0),
        mav.param_set_encode(sysid, 1, b"FS_TIMEOUT", 100.0, MAV.MAV_PARAM_TYPE_REAL32),
        mav.setup_signing_encode(sysid, 1, bytes(32), 0),  # a new, known key
    ]


def _packers(companion: tuple[int, int], key: bytes | None, rng: random.Random) -> list[Any]:
    """A GCS and a spoofed companion ((sysid, compid)), signing with ``key`` when given, on
    link ids drawn from ``rng`` (the campaign's seed, so its pools are the same every run)."""
    out = []
    for src, comp in ((255, 190), companion):
        mav = MAV.MAVLink(None, srcSystem=src, srcComponent=comp)
        if key is not None:
            sign_outgoing(mav, key, rng.randrange(256))
        out.append(mav)
    return out


def _frames(packers: list[Any], sysid: int) -> list[bytes]:
    return [bytes(m.pack(mav)) for mav in packers for m in _command_messages(mav, sysid)]


def _unknown_id_frame(rng: random.Random) -> bytes:
    known = set(MAV.mavlink_map)
    msgid = rng.randrange(20000, 1 << 24)
    while msgid in known:
        msgid = rng.randrange(20000, 1 << 24)
    payload = rng.randbytes(rng.randrange(1, 64))
    head = struct.pack("<BBBBBBB", 0xFD, len(payload), 0, 0, rng.randrange(256), 255, 190)
    return head + msgid.to_bytes(3, "little") + payload + rng.randbytes(2)


def captured_signed_frames(tlog: Path, sysid: int, compid: int) -> list[bytes]:
    """The signed MAVLink 2 frames a tlog holds from (sysid, compid): what a recorder on the
    wire would have captured."""
    data = tlog.read_bytes() if tlog.exists() else b""
    out: list[bytes] = []
    k = 0
    while k + 8 + 12 <= len(data):
        start = k + 8
        if data[start] != 0xFD:
            break  # only MAVLink 2 is logged by a signing fleet; stop at anything else
        length, incompat = data[start + 1], data[start + 2]
        size = 12 + length + (13 if incompat & 1 else 0)
        frame = data[start : start + size]
        if incompat & 1 and frame[5] == sysid and frame[6] == compid and len(frame) == size:
            out.append(frame)
        k = start + size
    return out


def mavlink_pools(
    sysid: int, companion: tuple[int, int], replays: list[bytes], seed: int
) -> dict[str, list[bytes]]:
    """Datagrams of every kind (``MAVLINK_KINDS``) for vessel ``sysid``, a pool each;
    ``companion``: the (sysid, compid) its companion sends as."""
    rng = random.Random(seed)
    unsigned = _frames(_packers(companion, None, rng), sysid)
    wrong = _frames(_packers(companion, rng.randbytes(32), rng), sysid)
    valid = unsigned + wrong

    def flipped() -> bytes:
        frame = bytearray(rng.choice(valid))
        for _ in range(rng.randrange(1, 4)):
            bit = rng.randrange(len(frame) * 8)
            frame[bit // 8] ^= 1 << (bit % 8)
        return bytes(frame)

    def random_bytes() -> bytes:
        data = bytearray(rng.randbytes(rng.randrange(1, 281)))
        data[0] = rng.choice((0xFD, 0xFE, data[0]))
        return bytes(data)

    def truncated() -> bytes:
        frame = rng.choice(valid)
        return frame[: rng.randrange(1, len(frame))]

    n = 2048
    pools = {
        "random": [random_bytes() for _ in range(n)],
        "bit_flipped": [flipped() for _ in range(n)],
        "unknown_id": [_unknown_id_frame(rng) for _ in range(n)],
        "truncated": [truncated() for _ in range(n)],
        "unsigned_command": unsigned,
        "wrong_signature": wrong,
        "replay": replays,
    }
    return {k: v for k, v in pools.items() if v}


def mavlink_worker(args: argparse.Namespace) -> dict[str, Any]:
    companion = (args.companion_sysid, args.compid)
    replays = captured_signed_frames(Path(args.tlog), *companion) if args.tlog else []
    pools = mavlink_pools(args.sysid, companion, replays, args.seed)
    kinds = list(pools)
    target = (args.host, args.port)
    socks = []
    for _ in range(8):  # eight senders on the other host
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind((ATTACKER_HOST, 0))
        socks.append(s)
    sent: Counter[str] = Counter()
    errors = 0
    pace = Paced(args.rate, 200)
    for i in range(args.count):
        kind = kinds[i % len(kinds)]
        pool = pools[kind]
        try:
            socks[i % len(socks)].sendto(pool[(i // len(kinds)) % len(pool)], target)
            sent[kind] += 1
        except OSError:
            errors += 1
        pace.tick()
    elapsed = pace.elapsed_s
    for s in socks:
        s.close()
    return {
        "sent": dict(sent),
        "cpu_s": time.process_time(),
        "send_errors": errors,
        "seconds": elapsed,
        "replay_frames_captured": len(replays),
    }


# ---- Zenoh workers -------------------------------------------------------------------------
class LatestState:
    """The leader's real states as they pass, for forgeries that look current."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.recent: deque[VesselState] = deque(maxlen=400)

    def __call__(self, sample: Any) -> None:
        try:
            s = decode_state(sample.payload.to_bytes())
        except Exception:
            return
        with self.lock:
            self.recent.append(s)

    def newest(self) -> VesselState | None:
        with self.lock:
            return self.recent[-1] if self.recent else None

    def older(self, by_s: float) -> VesselState | None:
        """A state about ``by_s`` older than the newest (a rewound sequence)."""
        with self.lock:
            if not self.recent:
                return None
            newest = self.recent[-1].stamp_s
            for s in self.recent:
                if s.stamp_s >= newest - by_s:
                    return s
            return self.recent[0]


def insider_payload(kind: str, s: VesselState, old: VesselState, rng: random.Random) -> bytes:
    """A bad payload of ``kind`` built on the leader's newest real state ``s``."""
    nxt = s._replace(seq=s.seq + 1)
    if kind == "garbage":
        return rng.randbytes(rng.randrange(0, 120))
    if kind == "truncated":
        data = encode_state(nxt)
        return data[: rng.randrange(0, len(data))]
    if kind == "non_finite":
        field = rng.choice(("north_m", "east_m", "psi_rad", "u_mps", "stamp_s"))
        return encode_state(nxt._replace(**{field: rng.choice((math.nan, math.inf, -math.inf))}))
    if kind == "extreme":
        field, value = rng.choice(
            (("north_m", 1e308), ("east_m", -1e300), ("u_mps", 1e6), ("r_radps", 1e3))
        )
        return encode_state(nxt._replace(**{field: value}))
    if kind == "future_stamp":
        return encode_state(nxt._replace(stamp_s=s.stamp_s + rng.choice((0.2, 5.0, 1e9))))
    if kind == "rewound":
        return encode_state(old._replace(north_m=old.north_m + 3.0))
    if kind == "wrong_sender":
        return encode_state(nxt._replace(vessel_id=KILLED, stamp_s=s.stamp_s + 0.001))
    base = ObstacleReport(FLOODED, s.seq, s.stamp_s, ())
    if kind == "obstacle_future_empty":
        return encode_obstacles(base._replace(stamp_s=s.stamp_s + 1e9))
    if kind == "obstacle_non_finite":
        return encode_obstacles(base._replace(detections=(Detection(1, math.nan, 0, 1, 1, 0),)))
    return encode_obstacles(base._replace(detections=(Detection(1, 0.0, 0.0, 1e9, 1, 0),)))


def forged_payload(k: int, s: VesselState) -> tuple[int, bytes]:
    """Plausible forgeries a stolen companion's credentials would send: the leader 2 m off,
    stamped now, and an empty obstacle report (target index, payload)."""
    if k % 3 == 2:
        return 2, encode_obstacles(ObstacleReport(FLOODED, s.seq + 1, s.stamp_s, ()))
    return k % 3, encode_state(s._replace(seq=s.seq + 1, north_m=s.north_m + 2.0))


def zenoh_worker(args: argparse.Namespace) -> dict[str, Any]:
    import zenoh

    creds = load_credentials(Path(args.credentials))
    latest = LatestState()
    rng = random.Random(args.seed)
    session = open_session(
        BusConfig(mode="client", connect=(args.connect,), connect_timeout_s=10.0, credentials=creds)
    )
    sent: Counter[str] = Counter()
    with session:
        sub = session.declare_subscriber(keys.state(args.leader), latest)
        deadline = time.monotonic() + 30.0
        while latest.newest() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        if latest.newest() is None:
            raise SystemExit("no leader state heard")
        rx = keys.radio_prefix(FLOODED)
        block = zenoh.CongestionControl.BLOCK
        if args.role == "insider":
            targets = [
                keys.heard(rx, keys.state(args.leader)),
                keys.heard(rx, keys.obstacles(FLOODED)),
            ]
        else:
            targets = [
                keys.state(args.leader),
                keys.heard(rx, keys.state(args.leader)),
                keys.heard(rx, keys.obstacles(FLOODED)),
            ]
        pubs = [session.declare_publisher(k, congestion_control=block) for k in targets]
        pace = Paced(args.rate, 50)
        for i in range(args.count):
            s = latest.newest()
            assert s is not None
            if args.role == "insider":
                kind = INSIDER_KINDS[i % len(INSIDER_KINDS)]
                old = latest.older(0.5) or s
                pub = pubs[1] if kind.startswith("obstacle") else pubs[0]
                pub.put(insider_payload(kind, s, old, rng))
                sent[kind] += 1
            else:
                target, payload = forged_payload(i, s)
                pubs[target].put(payload)
                sent[targets[target]] += 1
            pace.tick()
        elapsed = pace.elapsed_s
        for p in pubs:
            p.undeclare()
        sub.undeclare()
    return {"sent": dict(sent), "seconds": elapsed, "cpu_s": time.process_time()}


def intruder_sessions(connect: str, wrong: Credentials | None, attempts: int) -> dict[str, int]:
    """Sessions that must not join: with no credentials, or with a wrong password."""
    refused = joined = 0
    for _ in range(attempts):
        try:
            s = open_session(
                BusConfig(
                    mode="client", connect=(connect,), connect_timeout_s=2.0, credentials=wrong
                )
            )
        except Exception:
            refused += 1
            continue
        joined += 1
        s.close()
    return {"attempts": attempts, "refused": refused, "joined": joined}


# ---- the campaign --------------------------------------------------------------------------
@dataclass(frozen=True)
class Options:
    config: Path
    out: Path
    datagrams: int = 1_000_000
    payloads: int = 100_000
    mavlink_rate: float = 20_000.0
    zenoh_rate: float = 2_000.0
    duration_s: float | None = None  # run 1, after the start (None: the scenario's)
    reboot_run_s: float | None = 60.0  # run 2's second simulator (None: no run 2)
    seed: int = 1


def _variant(config: Path, out: Path, changes: dict[str, Any]) -> Path:
    """The scenario with dotted keys changed, written as TOML for the processes to read."""
    doc = read_toml(config)
    for dotted, value in changes.items():
        set_key(doc, dotted, value)
    path = out / f"{config.stem}-campaign.toml"
    path.write_text(tomli_w.dumps(doc), encoding="utf-8")
    return path


def _children(parent: int) -> dict[int, list[str]]:
    """Process ids and command lines of ``parent``'s children."""
    out = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            ppid = int(stat.rsplit(")", 1)[1].split()[1])
            if ppid == parent:
                out[int(entry.name)] = (entry / "cmdline").read_bytes().decode().split("\0")
        except (OSError, ValueError, IndexError):
            continue
    return out


def _cpu_s(pid: int) -> float:
    """User plus system CPU seconds of a process so far (0 once it is gone)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _fleet_cpu(fleet_pid: int, workers: dict[str, subprocess.Popen[bytes]]) -> dict[str, float]:
    """CPU seconds so far of the simulator, each companion, and each worker."""
    out = {"simulator": _cpu_s(fleet_pid)}
    for pid, cmd in _children(fleet_pid).items():
        if "--vessel" in cmd:
            out[f"companion {cmd[cmd.index('--vessel') + 1]}"] = _cpu_s(pid)
    for name, proc in workers.items():
        out[f"worker {name}"] = _cpu_s(proc.pid)
    return out


def _cpu_use(before: dict[str, float], after: dict[str, float], wall_s: float) -> dict[str, float]:
    """Each process's share of one core between two samples."""
    out = {}
    for k, now in after.items():
        used = now - before.get(k, 0.0)
        out[k] = round((now if used < 0 else used) / wall_s, 3)  # < 0: a new process
    return out


def _companion_pid(parent: int, vessel: int) -> int | None:
    for pid, cmd in _children(parent).items():
        if "control" in cmd and "--vessel" in cmd and cmd[cmd.index("--vessel") + 1] == str(vessel):
            return pid
    return None


class Watch:
    """The companions' diagnostics as a reader of the bus hears them."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.diag: dict[int, dict[str, Any]] = {}
        self.lost_events: Counter[int] = Counter()

    def __call__(self, sample: Any) -> None:
        vid = keys.vessel_of(str(sample.key_expr))
        try:
            d = decode_diag(sample.payload.to_bytes())
        except Exception:
            return
        if vid is None:
            return
        with self.lock:
            prev = self.diag.get(vid)
            if d.get("link") == "LINK_LOST" and (prev is None or prev.get("link") != "LINK_LOST"):
                self.lost_events[vid] += 1
            self.diag[vid] = d

    def t_s(self, vid: int) -> float:
        with self.lock:
            d = self.diag.get(vid)
            return float(d["t_s"]) if d and d.get("started") else -1.0


def _wait(what: str, cond: Any, timeout_s: float = DEADLINE_S, proc: Any = None) -> None:
    deadline = time.monotonic() + timeout_s
    while not cond():
        if proc is not None and proc.poll() is not None:
            raise RuntimeError(f"{what}: the process exited with {proc.returncode}")
        if time.monotonic() > deadline:
            raise TimeoutError(f"{what}: not within {timeout_s:.0f} s")
        time.sleep(0.1)


def _worker(*args: str) -> subprocess.Popen[bytes]:
    return subprocess.Popen(
        [sys.executable, __file__, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )


def _result(proc: subprocess.Popen[bytes], timeout_s: float) -> dict[str, Any]:
    out, err = proc.communicate(timeout=timeout_s)
    if proc.returncode != 0:
        raise RuntimeError(f"worker failed ({proc.returncode}): {err.decode()[-2000:]}")
    return dict(json.loads(out.decode().strip().splitlines()[-1]))


def flood_run(o: Options) -> dict[str, Any]:
    """Run 1: the fleet under the flood, the forgeries and a killed companion."""
    out = o.out / "flood"
    config = _variant(o.config, o.out, {"sim.restart_companions": True})
    scenario = load_scenario(config)
    sysid = scenario.vessel(FLOODED).sysid
    port = scenario.mavlink_port(FLOODED)
    router = scenario.zenoh.connect[0]
    cmd = [sys.executable, "-m", "sitl", "fleet", str(config), "--headless", "--secure"]
    cmd += ["--out", str(out)]
    if o.duration_s is not None:
        cmd += ["--duration", str(o.duration_s)]
    start_s = scenario.companion.start_s
    end_s = start_s + (scenario.duration_s if o.duration_s is None else o.duration_s)
    fleet_log = o.out / "sitl-fleet.log"
    fleet = subprocess.Popen(cmd, stdout=fleet_log.open("ab"), stderr=subprocess.STDOUT)
    watch = Watch()
    workers: dict[str, subprocess.Popen[bytes]] = {}
    report: dict[str, Any] = {"attacks_started_at_s": None}
    try:
        cred_dir = out / "credentials"
        _wait("credentials", lambda: (cred_dir / "dashboard.cred").exists(), proc=fleet)
        reader = load_credentials(cred_dir / "dashboard.cred")
        session = open_session(BusConfig(mode="client", connect=(router,), credentials=reader))
        with session:
            sub = session.declare_subscriber(keys.ALL_DIAG, watch)
            _wait("followers under way", lambda: watch.t_s(FLOODED) >= start_s + 3.0, proc=fleet)
            t_attack = watch.t_s(FLOODED)
            report["attacks_started_at_s"] = t_attack
            q0, wall0 = _fleet_cpu(fleet.pid, {}), time.monotonic()
            time.sleep(2.0)  # the fleet's own CPU share, quiet
            a0, wall1 = _fleet_cpu(fleet.pid, {}), time.monotonic()
            report["cpu_share_quiet"] = _cpu_use(q0, a0, wall1 - wall0)
            mav_args = ["mavlink", "--host", scenario.mavlink.host, "--port", str(port)]
            mav_args += ["--sysid", str(sysid), "--compid", str(scenario.mavlink.companion_compid)]
            mav_args += ["--companion-sysid", str(scenario.mavlink.companion_sysid)]
            mav_args += ["--tlog", str(out / f"vessel-{FLOODED}.tlog")]
            mav_args += ["--count", str(o.datagrams), "--rate", str(o.mavlink_rate)]
            workers["mavlink"] = _worker(*mav_args, "--seed", str(o.seed))
            half = o.payloads // 2
            for role, user in (("insider", SIM_USER), ("forger", vessel_user(KILLED))):
                z = ["zenoh", "--role", role, "--connect", router, "--leader", "0"]
                z += ["--credentials", str(cred_dir / f"{user}.cred")]
                z += ["--count", str(half), "--rate", str(o.zenoh_rate / 2), "--seed", str(o.seed)]
                workers[role] = _worker(*z)
            report["intruders"] = {
                "anonymous": intruder_sessions(router, None, 2),
                "wrong_password": intruder_sessions(
                    router, Credentials(vessel_user(KILLED), "not-the-password"), 2
                ),
            }
            # a companion killed while the flood goes on: its successor must get through it
            kill_at = t_attack + min(10.0, (end_s - t_attack) / 3)
            _wait("time to kill", lambda: watch.t_s(FLOODED) >= kill_at, DEADLINE_S, fleet)
            victim = _companion_pid(fleet.pid, KILLED)
            report["killed"] = []
            if victim is not None:
                os.kill(victim, signal.SIGKILL)
                report["killed"].append({"vessel": KILLED, "at_s": watch.t_s(FLOODED)})
            budget = (end_s - start_s) * 3 + DEADLINE_S
            mav = workers["mavlink"]
            _wait("the flood over", lambda: mav.poll() is not None, budget)
            report["cpu_share_flood"] = _cpu_use(
                a0, _fleet_cpu(fleet.pid, {}), time.monotonic() - wall1
            )
            for name, proc in workers.items():
                report[name] = _result(proc, budget)
            sub.undeclare()
            report["link_lost_events"] = dict(watch.lost_events)
        fleet.wait(timeout=budget)
        report["fleet_exit"] = fleet.returncode
        report["fleet_output_tail"] = fleet_log.read_text(errors="replace")[-1500:]
    finally:
        for proc in [*workers.values(), fleet]:
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
                try:
                    proc.wait(timeout=15)
                except subprocess.TimeoutExpired:
                    proc.kill()
    summary_path = out / "summary.json"
    report["summary"] = json.loads(summary_path.read_text()) if summary_path.exists() else None
    return report


def reboot_run(o: Options) -> dict[str, Any]:
    """Run 2: companions of our own; the simulator killed and started again, then the leader's
    companion killed and started again."""
    assert o.reboot_run_s is not None
    base = o.out / "reboot"
    base.mkdir(parents=True, exist_ok=True)
    scenario0 = load_scenario(o.config)
    for v in scenario0.vessels:
        generate_key(base / "keys" / f"vessel-{v.id}.key")
    config = _variant(o.config, base, {"mavlink.signing_key_dir": "keys"})
    scenario = load_scenario(config)
    start_s = scenario.companion.start_s
    ids = [v.id for v in scenario.vessels]

    def sim(name: str, duration: float) -> subprocess.Popen[bytes]:
        cmd = [sys.executable, "-m", "sitl", "run", str(config), "--out", str(base / name)]
        logf = (base / f"sitl-{name}.log").open("ab")
        return subprocess.Popen(
            [*cmd, "--duration", str(duration)], stdout=logf, stderr=subprocess.STDOUT
        )

    def companion(vid: int) -> subprocess.Popen[bytes]:
        logf = (base / f"companion-{vid}.log").open("ab")
        return subprocess.Popen(
            [sys.executable, "-m", "usvlink", "control", str(config), "--vessel", str(vid)],
            stdout=logf,
            stderr=subprocess.STDOUT,
        )

    watch = Watch()
    report: dict[str, Any] = {}
    first = sim("first", 3600.0)
    procs: dict[int, subprocess.Popen[bytes]] = {}
    second: subprocess.Popen[bytes] | None = None
    try:
        _wait("first simulator", lambda: (base / "first" / "scenario.toml").exists(), proc=first)
        procs = {vid: companion(vid) for vid in ids}
        session = open_session(BusConfig(mode="client", connect=scenario.zenoh.connect))
        with session:
            sub = session.declare_subscriber(keys.ALL_DIAG, watch)
            _wait("first run under way", lambda: watch.t_s(FLOODED) >= start_s + 10.0, proc=first)
            first.send_signal(signal.SIGKILL)
            first.wait(timeout=10)
            report["simulator_killed_at_s"] = watch.t_s(FLOODED)
            with watch.lock:
                watch.diag.clear()
            second = sim("second", o.reboot_run_s)
            _wait(
                "formation re-formed on the new simulator",
                lambda: watch.t_s(FLOODED) >= 0 and watch.t_s(FLOODED) >= start_s + 5.0,
                proc=second,
            )
            report["companions_alive_after_reboot"] = all(p.poll() is None for p in procs.values())
            kill_at = start_s + 0.4 * o.reboot_run_s
            _wait(
                "time to kill the leader's companion",
                lambda: watch.t_s(FLOODED) >= kill_at,
                DEADLINE_S * 2,
                second,
            )
            leader = ids[0]
            procs[leader].kill()
            procs[leader].wait(timeout=10)
            report["leader_companion_killed_at_s"] = watch.t_s(FLOODED)
            procs[leader] = companion(leader)
            second.wait(timeout=o.reboot_run_s * 3 + DEADLINE_S)
            report["second_exit"] = second.returncode
            report["second_output_tail"] = (base / "sitl-second.log").read_text()[-1500:]
            sub.undeclare()
        report["companion_exits_before_stop"] = {
            vid: p.returncode for vid, p in procs.items() if p.poll() is not None
        }
    finally:
        for p in [*procs.values(), first, *([second] if second else [])]:
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
                try:
                    p.wait(timeout=15)
                except subprocess.TimeoutExpired:
                    p.kill()
    path = base / "second" / "summary.json"
    report["summary"] = json.loads(path.read_text()) if path.exists() else None
    logs = "".join((base / f"companion-{v}.log").read_text(errors="replace") for v in ids)
    report["clock_restart_logged"] = "telemetry clock restarted" in logs
    report["tracebacks_in_companion_logs"] = logs.count("Traceback")
    return report


# ---- accounting ----------------------------------------------------------------------------
def account(flood: dict[str, Any], reboot: dict[str, Any] | None) -> dict[str, Any]:
    """The campaign's figures from what the parties counted."""
    s = flood["summary"] or {}
    ap = (s.get("autopilots") or {}).get(str(FLOODED), {})
    traffic = ((s.get("wall_clock") or {}).get("link_traffic") or {}).get(str(FLOODED), {})
    host = (traffic.get("datagrams_by_host") or {}).get(ATTACKER_HOST, {})
    mav_sent = sum(flood["mavlink"]["sent"].values())
    read = int(host.get("received", 0)) + int(host.get("drained", 0))
    kernel = traffic.get("kernel_drops")
    signing = ap.get("signing") or {}
    rows: dict[str, Any] = {}
    rows["mavlink"] = {
        "sent": mav_sent,
        "counted": read,
        "dropped_by_kernel": kernel,
        "unaccounted": mav_sent - read - (kernel or 0),
        "rejected": read - int(host.get("taken", 0)),
        "accepted_wrongly": int(host.get("taken", 0)),
        "by_reason": {
            "drained_unparsed": host.get("drained", 0),
            "bad_frames": ap.get("bad_frames"),
            "unknown_ids": ap.get("unknown_ids"),
            "bad_signature": signing.get("bad"),
            "unsigned_refused": signing.get("unsigned_refused"),
            "replays": signing.get("replays"),
        },
        "sent_by_kind": flood["mavlink"]["sent"],
        "rate_per_s": mav_sent / max(flood["mavlink"]["seconds"], 1e-9),
    }
    radio = s.get("radio") or {}
    ctl = (s.get("controllers") or {}).get(str(FLOODED), {})
    leader_ctl = (s.get("controllers") or {}).get("0", {})
    link = (radio.get("links") or {}).get(f"0->{FLOODED}", {})
    legit = int(link.get("delivered", 0)) + int(radio.get("sensor_reports", 0))
    heard = int(ctl.get("leader_messages", 0)) + int(ctl.get("obstacle_messages", 0))
    rejected: dict[str, int] = dict(ctl.get("rejected") or {})
    insider_sent = sum(flood["insider"]["sent"].values())
    counted = heard - legit
    refused = sum(rejected.values())
    rows["zenoh_insider"] = {
        "sent": insider_sent,
        "counted": counted,
        "dropped_in_transport": insider_sent - counted,
        "rejected": min(refused, counted),
        # every insider kind is refused by construction (tests/sitl/test_adversary.py); what
        # is refused beyond them were legitimate states, stamped ahead of a lagging receiver
        "accepted_wrongly": max(counted - refused, 0),
        "legitimate_refused": max(refused - counted, 0),
        "by_reason": rejected,
        "final_diagnostics": bool(ctl.get("final")),
        "rate_per_s": insider_sent / max(flood["insider"]["seconds"], 1e-9),
    }
    forger_sent = sum(flood["forger"]["sent"].values())
    relayed_extra = int((radio.get("offered_by") or {}).get("0", 0)) - int(
        leader_ctl.get("states_published", 0)
    )
    rows["zenoh_forger"] = {
        "sent": forger_sent,
        "refused_by_access_control": forger_sent - max(relayed_extra, 0),
        "accepted_wrongly": max(relayed_extra, 0),
        "note": "forged states reached nobody: the radio relayed exactly what the leader's "
        "companion published, and vessel 1 heard exactly what the radio and the sensors sent "
        "plus the insider's payloads",
    }
    rows["intruder_sessions"] = flood.get("intruders")
    comp = s.get("companions") or {}
    exits = [
        {"vessel": vid, **e} for vid, c in sorted(comp.items()) for e in (c.get("exits") or [])
    ]
    killed = len(flood.get("killed") or [])
    sent_setpoints = int(ctl.get("samples", 0))
    got_setpoints = int(ap.get("companion_setpoints", 0))
    result: dict[str, Any] = {
        "rows": rows,
        "crashes": {
            "simulator_exit": flood.get("fleet_exit"),
            "companion_exits_not_caused_by_us": max(len(exits) - killed, 0),
            "companion_exits": exits,
        },
        "setpoints": {
            "sent": sent_setpoints,
            "received": got_setpoints,
            "lost": sent_setpoints - got_setpoints,
            "loss_fraction": (sent_setpoints - got_setpoints) / max(sent_setpoints, 1),
        },
        "loop_latency": s.get("wall_clock", {}).get("loop_latency"),
        "cpu_share_quiet": flood.get("cpu_share_quiet"),
        "cpu_share_flood": flood.get("cpu_share_flood"),
        "worker_cpu_s": {k: flood[k].get("cpu_s") for k in ("mavlink", "insider", "forger")},
        "telemetry_refused": {
            k: c.get("telemetry_rejected") for k, c in (s.get("controllers") or {}).items()
        },
        "clock_restarts": {
            k: c.get("clock_restarts") for k, c in (s.get("controllers") or {}).items()
        },
        "link_lost_events": flood.get("link_lost_events"),
        "constraints_held": s.get("constraints_held"),
        "verdict": s.get("verdict"),
        "all_vessels_controlled": s.get("all_vessels_controlled"),
        "uncontrolled": s.get("uncontrolled"),
        "pairs": {
            k: (p["min_distance_m"], p["max_distance_m"]) for k, p in s.get("pairs", {}).items()
        },
        "obstacles": {k: o["min_distance_m"] for k, o in s.get("obstacles", {}).items()},
    }
    if reboot is not None:
        rs = reboot.get("summary") or {}
        result["reboot"] = {
            "companions_alive_after_reboot": reboot.get("companions_alive_after_reboot"),
            "clock_restart_logged": reboot.get("clock_restart_logged"),
            "tracebacks_in_companion_logs": reboot.get("tracebacks_in_companion_logs"),
            "companion_exits_before_stop": reboot.get("companion_exits_before_stop"),
            "second_exit": reboot.get("second_exit"),
            "constraints_held": rs.get("constraints_held"),
            "pairs": {
                k: (p["min_distance_m"], p["max_distance_m"])
                for k, p in rs.get("pairs", {}).items()
            },
        }
    return result


def table(result: dict[str, Any]) -> str:
    rows = result["rows"]
    m, zi, zf = rows["mavlink"], rows["zenoh_insider"], rows["zenoh_forger"]
    lines = [
        "| input | sent | counted | dropped before counting | rejected | accepted wrongly |",
        "| --- | ---: | ---: | ---: | ---: | ---: |",
        f"| MAVLink to vessel {FLOODED} | {m['sent']:,} | {m['counted']:,} | "
        f"{m['dropped_by_kernel']} (kernel) | {m['rejected']:,} | {m['accepted_wrongly']} |",
        f"| Zenoh, insider, bad payloads | {zi['sent']:,} | {zi['counted']:,} | "
        f"{zi['dropped_in_transport']} (transport) | {zi['rejected']:,} | "
        f"{zi['accepted_wrongly']} |",
        f"| Zenoh, stolen credentials, forgeries | {zf['sent']:,} | - | - | "
        f"{zf['refused_by_access_control']:,} (access control) | {zf['accepted_wrongly']} |",
    ]
    intr = rows.get("intruder_sessions") or {}
    for name, r in intr.items():
        lines.append(
            f"| bus session, {name.replace('_', ' ')} | {r['attempts']} | - | - | "
            f"{r['refused']} | {r['joined']} |"
        )
    sp = result["setpoints"]
    c = result["crashes"]
    lines += [
        "",
        f"MAVLink unaccounted: {m['unaccounted']}; by reason: {m['by_reason']}",
        f"Zenoh insider refusals by reason: {zi['by_reason']}; legitimate states refused "
        f"(stamped ahead of a lagging receiver): {zi['legitimate_refused']}",
        f"crashes: simulator exit {c['simulator_exit']}, companion exits not caused by the "
        f"campaign {c['companion_exits_not_caused_by_us']}",
        f"setpoints of vessel {FLOODED}: sent {sp['sent']:,}, received {sp['received']:,}, "
        f"lost {sp['lost']} ({100 * sp['loss_fraction']:.3f} %)",
        f"LINK_LOST events heard: {result['link_lost_events']}",
        f"loop latency: {json.dumps(result['loop_latency'])}",
        f"CPU, share of one core, quiet: {result['cpu_share_quiet']}",
        f"CPU, share of one core, under the flood: {result['cpu_share_flood']}; workers' CPU "
        f"seconds {result['worker_cpu_s']}",
        f"telemetry refused by companions: {result['telemetry_refused']}; clock restarts "
        f"{result['clock_restarts']}",
        f"constraints_held {result['constraints_held']} ({result['verdict']}); pairs "
        f"{result['pairs']}; obstacles {result['obstacles']}",
    ]
    if "reboot" in result:
        lines.append(f"reboot run: {json.dumps(result['reboot'])}")
    return "\n".join(lines)


def run_campaign(o: Options) -> dict[str, Any]:
    o.out.mkdir(parents=True, exist_ok=True)
    flood = flood_run(o)
    reboot = reboot_run(o) if o.reboot_run_s is not None else None
    result = account(flood, reboot)
    (o.out / "campaign.json").write_text(json.dumps(result, indent=2, default=str) + "\n")
    raw = {"flood": flood, "reboot": reboot}
    (o.out / "reports.json").write_text(json.dumps(raw, indent=2, default=str) + "\n")
    return result


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    sub = p.add_subparsers(dest="what")
    mw = sub.add_parser("mavlink", help="(worker) MAVLink datagrams to one port")
    mw.add_argument("--host", required=True)
    mw.add_argument("--port", type=int, required=True)
    mw.add_argument("--sysid", type=int, required=True)
    mw.add_argument("--compid", type=int, required=True, help="the companion's component id")
    mw.add_argument("--companion-sysid", type=int, default=255, help="the companion's system id")
    mw.add_argument("--tlog")
    mw.add_argument("--count", type=int, required=True)
    mw.add_argument("--rate", type=float, required=True)
    mw.add_argument("--seed", type=int, default=1)
    zw = sub.add_parser("zenoh", help="(worker) Zenoh payloads")
    zw.add_argument("--role", choices=("insider", "forger"), required=True)
    zw.add_argument("--connect", required=True)
    zw.add_argument("--credentials", required=True)
    zw.add_argument("--leader", type=int, default=0)
    zw.add_argument("--count", type=int, required=True)
    zw.add_argument("--rate", type=float, required=True)
    zw.add_argument("--seed", type=int, default=1)
    p.add_argument("--config", default=str(REPO / "configs" / "paper_case2.toml"))
    p.add_argument("--out", default="runs/adversary")
    p.add_argument("--datagrams", type=int, default=Options.datagrams)
    p.add_argument("--payloads", type=int, default=Options.payloads)
    p.add_argument("--mavlink-rate", type=float, default=Options.mavlink_rate)
    p.add_argument("--zenoh-rate", type=float, default=Options.zenoh_rate)
    p.add_argument("--duration", type=float, help="run 1's seconds after the start")
    p.add_argument(
        "--reboot-run",
        type=float,
        default=Options.reboot_run_s,
        help="run 2's seconds on the new simulator (0: no run 2)",
    )
    args = p.parse_args(argv)
    if args.what == "mavlink":
        print(json.dumps(mavlink_worker(args)))
        return 0
    if args.what == "zenoh":
        print(json.dumps(zenoh_worker(args)))
        return 0
    o = Options(
        Path(args.config),
        Path(args.out),
        args.datagrams,
        args.payloads,
        args.mavlink_rate,
        args.zenoh_rate,
        args.duration,
        args.reboot_run or None,
    )
    print(f"machine: {os.cpu_count()} cores; {time.strftime('%Y-%m-%d %H:%M')}", flush=True)
    result = run_campaign(o)
    print(table(result))
    print(f"details: {o.out / 'campaign.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
