"""``sitl``: the simulator's command line."""

from __future__ import annotations

import argparse
import math
import os
import signal
import sys
import time
import tomllib
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from sitl.autopilot.rcin import RC_INPUT_ON_ARRIVAL
from sitl.autopilot.streams import autopilot_loop, loop_pattern
from sitl.scenario import World, load_world
from usvlink._cli import run
from usvlink.control.conditions import check_funnel_conditions
from usvlink.control.sampling import (
    radio_failsafe_warning,
    sampling_warnings,
    scaling_notes,
    setpoint_rate_warning,
)


@contextmanager
def progress_bar(enabled: bool, label: str) -> Iterator[object]:
    """A rich progress bar of simulated time and speed on a terminal; nothing otherwise."""
    if not enabled:
        yield None
        return
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        TextColumn("{task.completed:.0f}/{task.total:.0f} s simulated, {task.fields[speed]}"),
        TimeElapsedColumn(),
        transient=True,
    ) as bar:
        task = bar.add_task(label, total=1.0, speed="--")
        last: list[float] = []

        def update(t_s: float, total_s: float) -> None:
            now = time.monotonic()
            speed = "--"
            if last and now > last[0]:
                speed = f"{(t_s - last[1]) / (now - last[0]):.2f}x"
            last[:] = [now, t_s]
            bar.update(task, completed=t_s, total=total_s, speed=speed)

        yield update


def with_seed(world: World, seed: int | None) -> World:
    """The world with ``--seed`` as its radio's seed, when given."""
    return world if seed is None else world.variant({"sim.radio.seed": seed})


def parse_setting(text: str) -> tuple[str, Any]:
    """``KEY=VALUE`` of ``--set``: a dotted scenario key and a TOML value (``true``, ``0.002``,
    ``"signed"``); a bare word that is no TOML value is taken as a string."""
    key, sep, value = text.partition("=")
    if not sep or not key.strip():
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    try:
        parsed = tomllib.loads(f"v = {value.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        parsed = value.strip()
    return key.strip(), parsed


def with_settings(world: World, settings: list[tuple[str, Any]] | None) -> World:
    """The world with ``--set`` keys changed and validated again (a key the scenario does not
    accept is an error naming it)."""
    return world.variant(dict(settings)) if settings else world


def with_params(world: World, path: str | None) -> World:
    """The world with every vessel's parameter file extended by a MAVProxy ``.parm`` file
    (``--params``); a name or value the autopilot does not take is an error naming it."""
    if path is None:
        return world
    from sitl.autopilot.params import load_parm

    values = load_parm(Path(path))
    return world.variant({f"sim.autopilot.params.{k}": v for k, v in values.items()})


def _offline(args: argparse.Namespace) -> int:
    from sitl.offline import run_offline
    from sitl.replay import read_networked_timing, replay_world

    world = with_settings(with_seed(load_world(args.config), args.seed), args.set)
    replay = None
    if args.timing_from is not None:
        world = replay_world(world, Path(args.timing_from))
        replay = read_networked_timing(world, Path(args.timing_from))
        for what, count in replay.notes.items():
            print(f"note: replay approximated at {count} samples: {what}", file=sys.stderr)
        for what, count in replay.followed.items():
            print(f"note: replay followed {count}: {what}", file=sys.stderr)
    warn_sampling(world)
    out = Path(args.out)
    show = sys.stderr.isatty() and not args.quiet
    with progress_bar(show, world.name) as update:
        summary = run_offline(world, out, update, replay)  # type: ignore[arg-type]
    print(format_summary(summary))
    print(f"run directory: {out}")
    return 0


def format_summary(summary: dict[str, Any]) -> str:
    """A few human lines from a summary.json dict."""
    rate = float(summary["control_rate_hz"])
    held = summary.get("verdict") or ("held" if summary["constraints_held"] else "VIOLATED")
    lines = [f"{summary['scenario']} ({summary['mode']}, {summary['duration_s']:.0f} s): {held}"]
    for key, p in summary["pairs"].items():
        funnel = (
            f"; e1/e2 outside funnel {p['funnel_violations'] / rate:.2f} s"
            if p["funnel_violations"] is not None
            else ""
        )
        lines.append(
            f"  pair {key}: distance {p['min_distance_m']:.3f}..{p['max_distance_m']:.3f} m "
            f"within ({p['R_m']:g}, {p['L']:g}); final error {p['final_distance_error_m']:.3f} m, "
            f"{p['final_angle_error_rad']:.3f} rad{funnel}"
        )
    for vid, o in summary["obstacles"].items():
        lines.append(
            f"  vessel {vid} to obstacle {o['obstacle_id']}: min {o['min_distance_m']:.3f} m "
            f"(R_m {o['R_m']:g})"
        )
    for vid, b in (summary.get("law_bound") or {}).items():
        if b["longest_s"] >= LAW_BOUND_SHOWN_S:
            lines.append(
                f"  vessel {vid} at the law's own bound for {100.0 * b['fraction']:.1f} % of "
                f"samples, up to {b['longest_s']:.1f} s at a time"
            )
    lines.extend(f"  violation: {v}" for v in summary.get("violations", []))
    return "\n".join(lines)


#: ``format_summary`` names a follower that stayed at the law's bound this long at a time
LAW_BOUND_SHOWN_S = 1.0


@contextmanager
def stop_on_signals() -> Iterator[Callable[[], bool]]:
    """SIGINT and SIGTERM set a flag (the loops poll it and stop cleanly) while inside."""
    stop: list[int] = []

    def on_signal(signum: int, _frame: object) -> None:
        stop.append(signum)

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield lambda: bool(stop)
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


def load_checked(path: str) -> World:
    """A scenario file for a run: validated, and the paper's start conditions checked."""
    world = load_world(path)
    check_funnel_conditions(world.fleet, world.initial_poses(), world.obstacle_table())
    warn_sampling(world)
    return world


def warn_sampling(world: World) -> None:
    """Say on stderr which followers' outer gains the scenario scales down, which outer loops
    are too fast for the control rate, and whether the autopilots' loop can stream at it (a
    tuning may be run on purpose past the bound, as the benches do, so this never refuses)."""
    for key, what in scaling_notes(world.fleet):
        print(f"note: {key}: {what}", file=sys.stderr)
    for key, why in sampling_warnings(world.fleet):
        print(f"warning: {key}: {why}", file=sys.stderr)
    loop = loop_rate_warning(world)
    if loop is not None:
        print(f"warning: sim.autopilot.params.SCHED_LOOP_RATE: {loop}", file=sys.stderr)
    too_slow = radio_failsafe_warning(world.fleet)
    if too_slow is not None:
        print("warning: {}: {}".format(*too_slow), file=sys.stderr)
    too_fast = setpoint_rate_warning(world.fleet)
    if too_fast is not None:
        key, why = too_fast
        if world.autopilot.rc_input == RC_INPUT_ON_ARRIVAL:
            # the paper's loop, on purpose: said as a note, for the Rover it is not
            print(
                f"note: {key}: the simulated autopilots read each setpoint as it arrives "
                f'([sim.autopilot] rc_input = "on_arrival"); {why}',
                file=sys.stderr,
            )
        else:
            print(f"warning: {key}: {why}", file=sys.stderr)


def loop_rate_warning(world: World) -> str | None:
    """Why the simulated autopilots' main loop will not stream ODOMETRY at the control rate
    on a regular clock (``sitl.autopilot.streams.LoopClock``), or None."""
    loop = autopilot_loop(world.autopilot.params)
    rate_hz = world.fleet.controller.control_rate_hz
    pattern = loop_pattern(loop, rate_hz)
    if pattern is None:
        return None
    sent_s = loop.cap(1.0 / rate_hz)
    ticks = sent_s / loop.period_s
    short_ms = math.floor(ticks + 1e-6) * loop.period_s * 1e3
    long_ms = math.ceil(ticks - 1e-6) * loop.period_s * 1e3
    offline = (
        "sitl offline samples the same"
        if pattern == "uneven"
        else "sitl offline samples the same on its physics steps (the ticks fall between "
        "control samples)"
    )
    return (
        f"at {loop.rate_hz} Hz the autopilots send ODOMETRY "
        f"every {sent_s * 1e3:g} ms on {loop.period_s * 1e3:g} ms loop ticks ({short_ms:.4g} "
        f"and {long_ms:.4g} ms apart), {1.0 / sent_s:.4g} Hz on average where "
        f"controller.control_rate_hz asks {rate_hz:g} Hz; networked companions sample so, "
        + offline
    )


def run_directory(arg: str | None, scenario_name: str) -> Path:
    if arg:
        return Path(arg)
    return Path("runs") / f"{scenario_name}-{time.strftime('%Y%m%d-%H%M%S')}"


def _finish(summary: dict[str, Any] | None, out: Path) -> int:
    if summary is not None:
        print(format_summary(summary))
    print(f"run directory: {out}")
    return 0


def security_of(args: argparse.Namespace, world: World) -> tuple[bool, bool]:
    """(sign, secure bus) from ``[sim] security``, raised by ``--sign`` or ``--secure``."""
    from sitl.scenario import Security

    level = world.sim.security
    secure = args.secure or level == Security.SECURE
    return (secure or args.sign or level == Security.SIGNED, secure)


def _await_companions(sim: Any, should_stop: Any) -> bool:
    """Hold simulated time at 0 until every vessel's companion is on the bus (their
    liveliness tokens), as ``sitl fleet`` does for the companions it starts; false if told to
    stop or if they are not all up within ``sitl.fleet.READY_TIMEOUT_S``."""

    from sitl.fleet import READY_POLL_S, READY_TIMEOUT_S

    if sim.bus is None:
        print("sitl: error: --await-companions needs the Zenoh bus", file=sys.stderr)
        return False
    ids = {v.id for v in sim.world.fleet.vessels}
    print(f"waiting for the companions of vessels {sorted(ids)}", flush=True)
    deadline = time.monotonic() + READY_TIMEOUT_S
    while sim.bus.alive() != ids:
        if should_stop():
            return False
        if time.monotonic() > deadline:
            missing = sorted(ids - sim.bus.alive())
            print(f"sitl: error: companions {missing} not up", file=sys.stderr)
            return False
        time.sleep(READY_POLL_S)
    return True


def _run(args: argparse.Namespace) -> int:
    from sitl.keys import bus_plan, plan_signing
    from sitl.run import FleetSim

    world = with_params(with_seed(load_checked(args.config), args.seed), args.params)
    duration = args.duration if args.duration is not None else world.duration_s
    out = run_directory(args.out, world.name)
    sign, secure_bus = security_of(args, world)
    signing = plan_signing(world, out, sign)
    secure = bus_plan(world, out) if secure_bus else None
    with (
        stop_on_signals() as should_stop,
        FleetSim(
            world, out, args.speedup, signing=signing, bus_plan=secure, lockstep=args.lockstep
        ) as sim,
    ):
        for line in sim.endpoint_lines():
            print(line, flush=True)
        if args.await_companions and not _await_companions(sim, should_stop):
            return 1
        pace = "in lockstep with the companions" if args.lockstep else f"at {args.speedup:g}x"
        print(f"running {duration:g} s {pace}; Ctrl-C stops", flush=True)
        sim.run(duration, should_stop)
        summary = sim.finish()
    return _finish(summary, out)


def _fleet(args: argparse.Namespace) -> int:
    import subprocess

    from sitl.fleet import run_fleet
    from sitl.keys import bus_plan

    world = with_params(with_seed(load_checked(args.config), args.seed), args.params)
    out = run_directory(args.out, world.name)
    sign, secure_bus = security_of(args, world)
    secure = bus_plan(world, out) if secure_bus else None
    dashboard: subprocess.Popen[bytes] | None = None
    if not args.headless:
        # the dashboard owns the terminal; it is a process of its own (Zenoh and fork don't mix)
        creds = [] if secure is None else ["--zenoh-credentials", str(secure.file("dashboard"))]
        # its own copy of the GCS stream: gcs_output (14550) stays the operator's
        monitor = world.fleet.mavlink.dashboard_endpoint
        stream = f"udpin:{monitor.host}:{monitor.port}" if monitor is not None else "none"
        dashboard = subprocess.Popen(
            [sys.executable, "-m", "usvlink", "dashboard", str(args.config), *creds,
             "--mavlink", stream]
        )  # fmt: skip
    show = args.headless and sys.stderr.isatty()
    with stop_on_signals() as signalled, progress_bar(show, world.name) as update:

        def should_stop() -> bool:
            return signalled() or (dashboard is not None and dashboard.poll() is not None)

        try:
            summary = run_fleet(
                world,
                Path(args.config),
                out,
                args.duration,
                args.speedup,
                should_stop,
                sign=sign,
                secure=secure,
                dashboard_stream=dashboard is not None,
                lockstep=args.lockstep,
                on_started=None
                if dashboard is not None or show
                else lambda sim: print("\n".join(sim.endpoint_lines()), flush=True),
                progress=update,  # type: ignore[arg-type]
            )
        finally:
            if dashboard is not None:
                if dashboard.poll() is None:
                    dashboard.terminate()
                try:
                    dashboard.wait(timeout=3)
                except subprocess.TimeoutExpired:
                    dashboard.kill()
    return _finish(summary, out)


#: ``sitl fleet`` with no scenario: the paper's Case 2 from the checkout this package runs from,
#: whatever the working directory.
DEFAULT_SCENARIO = Path(__file__).resolve().parent.parent / "configs" / "paper_case2.toml"

SEED_HELP = "the radio's seed (default: [sim.radio] seed)"

PARAMS_HELP = (
    "a MAVProxy .parm file of autopilot parameters for every vessel, over the scenario's "
    "[sim.autopilot] params (docs/mavlink.md)"
)

SIGN_HELP = (
    'MAVLink 2 signing with new keys in DIR/keys (as [sim] security = "signed"; a '
    "scenario's [mavlink] signing_key_dir turns it on by itself)"
)


SECURE_HELP = (
    "signing, and an authenticated bus: credentials made in DIR/credentials, each companion "
    'may publish only its own keys (as [sim] security = "secure")'
)
LOCKSTEP_HELP = (
    "no wall clock: simulated time moves on once every companion has answered its latest "
    "telemetry (companions run with usvlink control --lockstep); as fast as the processes go, "
    "and the same scenario and seed give the same run"
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="sitl", description="usvlink fleet simulator")
    parser.add_argument("-v", "--verbose", action="store_true", help="log at debug level")
    sub = parser.add_subparsers(dest="command", required=True)
    off = sub.add_parser("offline", help="closed loop in one process, no networking")
    off.add_argument("config", help="scenario TOML file")
    off.add_argument("--out", required=True, help="run directory to write")
    off.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    off.add_argument("--seed", type=int, help=SEED_HELP)
    off.add_argument(
        "--set",
        action="append",
        type=parse_setting,
        metavar="KEY=VALUE",
        help="change a scenario key for this run (repeatable), e.g. scenario.duration_s=20",
    )
    off.add_argument(
        "--timing-from",
        metavar="RUN_DIR",
        help="replay a networked run's own timing (sitl fleet's run directory of the same "
        "scenario): its companions' samples and leader states, its setpoints' actions",
    )
    off.set_defaults(func=_offline)
    run = sub.add_parser("run", help="the fleet in real time behind MAVLink endpoints")
    run.add_argument("config", help="scenario TOML file")
    run.add_argument("--duration", type=float, help="simulated seconds (default: the scenario's)")
    run.add_argument("--speedup", type=float, default=1.0, help="simulated time per wall time")
    run.add_argument("--out", help="run directory (default runs/<scenario>-<time>)")
    run.add_argument("--seed", type=int, help=SEED_HELP)
    run.add_argument("--sign", action="store_true", help=SIGN_HELP)
    run.add_argument("--params", metavar="FILE", help=PARAMS_HELP)
    run.add_argument("--secure", action="store_true", help=SECURE_HELP)
    run.add_argument("--lockstep", action="store_true", help=LOCKSTEP_HELP)
    run.add_argument(
        "--await-companions",
        action="store_true",
        help="hold simulated time at 0 until every vessel's companion is on the bus",
    )
    run.set_defaults(func=_run)
    fl = sub.add_parser("fleet", help="simulator plus one usvlink controller process per vessel")
    fl.add_argument(
        "config",
        nargs="?",
        default=str(DEFAULT_SCENARIO),
        help="scenario TOML (default: the paper's Case 2, configs/paper_case2.toml)",
    )
    fl.add_argument("--headless", action="store_true", help="no dashboard")
    fl.add_argument("--duration", type=float, help="simulated seconds after the start")
    fl.add_argument("--speedup", type=float, default=1.0, help="simulated time per wall time")
    fl.add_argument("--out", help="run directory (default runs/<scenario>-<time>)")
    fl.add_argument("--seed", type=int, help=SEED_HELP)
    fl.add_argument("--sign", action="store_true", help=SIGN_HELP)
    fl.add_argument("--params", metavar="FILE", help=PARAMS_HELP)
    fl.add_argument("--secure", action="store_true", help=SECURE_HELP)
    fl.add_argument("--lockstep", action="store_true", help=LOCKSTEP_HELP)
    fl.set_defaults(func=_fleet)
    sw = sub.add_parser("sweep", help="a campaign of offline runs, on local processes or Dask")
    sw.add_argument("campaign", help="campaign TOML file (docs/campaigns.md)")
    sw.add_argument("--out", required=True, help="sweep directory (an existing one resumes)")
    sw.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="local processes")
    sw.add_argument("--scheduler", help="a Dask scheduler's address, e.g. tcp://10.0.0.2:8786")
    sw.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    sw.set_defaults(func=_sweep)
    return parser


def _sweep(args: argparse.Namespace) -> int:
    from sitl.campaign import load_campaign
    from sitl.sweep import run_campaign

    campaign = load_campaign(args.campaign)
    out = Path(args.out)
    base = str(campaign.base_path)
    show = sys.stderr.isatty() and not args.quiet
    with (
        stop_on_signals() as should_stop,
        sweep_executor(args.workers, args.scheduler, base) as executor,
        sweep_progress(show, campaign.name) as update,
    ):
        counts = run_campaign(campaign, out, executor, should_stop, update)
    print(
        f"{campaign.name}: {counts['total']} runs, {counts['skipped']} already done, "
        f"{counts['done']} run now ({counts['failed']} failed), {counts['remaining']} left"
    )
    print(f"sweep directory: {out}")
    if counts["remaining"]:
        print("stopped early: the same command resumes it")
        return 130
    return 0


@contextmanager
def sweep_executor(workers: int, scheduler: str | None, base_path: str) -> Iterator[Any]:
    """A local process pool, or a Dask cluster's executor when ``scheduler`` is given; the
    kernel warmed once per worker either way."""
    from sitl.sweep import local_executor, warm

    if scheduler is None:
        pool = local_executor(max(1, workers), base_path)
        try:
            yield pool
        finally:
            pool.shutdown(wait=True, cancel_futures=True)
        return
    try:
        from distributed import Client
    except ImportError as exc:
        raise SystemExit(
            "sitl: error: --scheduler needs Dask distributed: pip install -e '.[cluster]'"
        ) from exc
    with Client(scheduler) as client:
        client.run(warm, base_path)
        yield client.get_executor()


@contextmanager
def sweep_progress(show: bool, name: str) -> Iterator[Callable[[int, int, int], None]]:
    """``update(done, failed, total)``: a bar with the points done, failures and ETA."""
    if not show:
        yield lambda done, failed, total: None
        return
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    columns = (
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[failed]} failed"),
        TimeElapsedColumn(),
        TextColumn("ETA"),
        TimeRemainingColumn(),
    )
    with Progress(*columns, transient=False) as bar:
        task = bar.add_task(name, total=None, failed=0)

        def update(done: int, failed: int, total: int) -> None:
            bar.update(task, completed=done, total=total, failed=failed)

        yield update


def main(argv: Sequence[str] | None = None) -> int:
    return run(build_parser(), argv)
