"""``usvlink``: the companion computer's command line."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from usvlink._cli import run


def _report(args: argparse.Namespace) -> int:
    directory = Path(args.run_dir)
    if (directory / "campaign.json").exists():
        from usvlink.report.sweep import write_sweep_report

        paths = write_sweep_report(directory)
    else:
        from usvlink.report.figures import write_report

        paths = write_report(directory)
    for path in paths:
        print(path)
    return 0


def _control(args: argparse.Namespace) -> int:
    import contextlib
    import signal

    from usvlink.bus.access import load_credentials
    from usvlink.bus.session import BusConfig, open_session
    from usvlink.companion.loop import Companion
    from usvlink.companion.samplelog import SampleLog
    from usvlink.mavlink.link import AutopilotLink
    from usvlink.mavlink.signing import load_key
    from usvlink.scenario import load_scenario

    scenario = load_scenario(args.config)
    try:
        vessel = scenario.vessel(args.vessel)
    except KeyError:
        print(f"usvlink: error: no vessel {args.vessel} in {args.config}", file=sys.stderr)
        return 2
    if args.lockstep:
        from usvlink.companion.scheduling import batch_scheduling

        batch_scheduling()  # before Zenoh starts its threads: they inherit it
    mv = scenario.mavlink
    connection = args.connection or f"udpout:{mv.host}:{scenario.mavlink_port(vessel.id)}"
    key_file = Path(args.signing_key) if args.signing_key else scenario.signing_key_file(vessel.id)
    signing_key = load_key(key_file) if key_file is not None else None
    creds = load_credentials(Path(args.zenoh_credentials)) if args.zenoh_credentials else None
    connect = tuple(args.connect) if args.connect else scenario.zenoh.connect
    prefix = (
        args.prefix
        if args.prefix is not None
        else scenario.companion.receive_prefix.format(id=vessel.id)
    )
    stop: list[int] = []

    def on_signal(signum: int, _frame: object) -> None:
        stop.append(signum)

    # Until the links are up nothing has been commanded: a signal simply ends the process (a
    # Python handler would wait for a blocking Zenoh open to return).
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    with (
        AutopilotLink(
            connection,
            mv.companion_sysid,
            mv.companion_compid,
            vessel.sysid,
            signing_key,
        ) as link,
        open_session(
            BusConfig(
                mode="client",
                connect=connect,
                connect_timeout_s=scenario.companion.router_timeout_s,
                credentials=creds,
            )
        ) as session,
        contextlib.ExitStack() as resources,
    ):
        sample_log = (
            resources.enter_context(SampleLog(Path(args.sample_log)))
            if args.sample_log and vessel.follower is not None
            else None
        )
        companion = resources.enter_context(
            Companion(scenario, vessel.id, link, session, prefix, args.lockstep, sample_log)
        )
        signal.signal(signal.SIGINT, on_signal)
        signal.signal(signal.SIGTERM, on_signal)
        companion.run(lambda: bool(stop))
    return 0


def _dashboard(args: argparse.Namespace) -> int:
    import signal

    from usvlink.bus.access import wait_for_credentials
    from usvlink.bus.session import BusConfig, open_session
    from usvlink.dashboard.live import run_dashboard
    from usvlink.scenario import load_scenario

    scenario = load_scenario(args.config)
    connect = tuple(args.connect) if args.connect else scenario.zenoh.connect
    gcs = scenario.mavlink.gcs_endpoint
    if args.mavlink is not None:
        mavlink_url = None if args.mavlink == "none" else args.mavlink
    else:
        mavlink_url = f"udpin:{gcs.host}:{gcs.port}" if gcs is not None else None
    stop: list[int] = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    creds_file = Path(args.zenoh_credentials) if args.zenoh_credentials else None

    def session() -> Any:
        creds = wait_for_credentials(creds_file) if creds_file is not None else None
        return open_session(BusConfig(mode="client", connect=connect, credentials=creds))

    run_dashboard(
        scenario,
        session,
        mavlink_url,
        lambda: bool(stop),
        export_svg=Path(args.export_svg) if args.export_svg else None,
    )
    return 0


def _bus_echo(args: argparse.Namespace) -> int:
    """Print the bus's live samples on KEY as JSON lines until the count, the duration or
    Ctrl-C ends it."""
    import queue
    import signal
    import time

    from usvlink.bus.access import load_credentials
    from usvlink.bus.echo import echo_line
    from usvlink.bus.session import BusConfig, open_session
    from usvlink.bus.subscriptions import Subscriptions
    from usvlink.scenario import load_scenario

    if args.connect:
        connect = tuple(args.connect)
    elif args.config:
        connect = load_scenario(args.config).zenoh.connect
    else:
        connect = ("tcp/127.0.0.1:7447",)
    creds = load_credentials(Path(args.zenoh_credentials)) if args.zenoh_credentials else None
    stop: list[int] = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    inbox: queue.SimpleQueue[tuple[str, str, bytes]] = queue.SimpleQueue()
    deadline = time.monotonic() + args.duration if args.duration else None
    printed = 0
    config = BusConfig(mode="client", connect=connect, credentials=creds)
    with open_session(config) as session, Subscriptions(session) as subs:
        subs.subscribe(
            args.key,
            lambda s: inbox.put((str(s.key_expr), str(s.encoding), s.payload.to_bytes())),
        )
        while not stop and (args.count is None or printed < args.count):
            if deadline is not None and time.monotonic() >= deadline:
                break
            try:
                key, encoding, payload = inbox.get(timeout=0.1)
            except queue.Empty:
                continue
            print(echo_line(key, encoding, payload), flush=True)
            printed += 1
    return 0


def _setup_signing(args: argparse.Namespace) -> int:
    """Send a vessel's key to a real autopilot (SETUP_SIGNING), as MAVProxy's ``signing setup``
    does; ArduPilot stores it and signs from then on."""
    from usvlink.mavlink.link import open_mavlink2
    from usvlink.mavlink.signing import load_key, signing_timestamp

    key = load_key(Path(args.key_file))
    conn = open_mavlink2(args.connection, args.sysid, args.compid)
    try:
        conn.mav.setup_signing_send(args.target_sysid, 1, key, signing_timestamp())
    finally:
        conn.close()
    print(f"SETUP_SIGNING sent to sysid {args.target_sysid}; reconnect with --signing-key")
    return 0


def _bus_router(args: argparse.Namespace) -> int:
    """A companion host's own Zenoh router, linked to the others, until Ctrl-C or SIGTERM."""
    import signal
    import threading

    from usvlink.bus.access import fleet_acl, load_credentials
    from usvlink.bus.session import BusConfig, open_session
    from usvlink.scenario import load_scenario

    scenario = load_scenario(args.config)
    secure = args.dictionary is not None
    if secure and args.credentials is None:
        print(
            "usvlink: error: --dictionary needs --credentials (the router's own)", file=sys.stderr
        )
        return 2
    config = BusConfig(
        mode="router",
        connect=tuple(args.connect or ()),
        listen=tuple(args.listen),
        credentials=load_credentials(Path(args.credentials)) if args.credentials else None,
        dictionary_file=args.dictionary,
        access_control=fleet_acl(
            [v.id for v in scenario.vessels], tuple(args.upstream_interface or ())
        )
        if secure
        else None,
    )
    done = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: done.set())
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    with open_session(config):
        print(f"router on {', '.join(args.listen)}", flush=True)
        while not done.wait(0.5):
            pass
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="usvlink", description="USV formation companion")
    parser.add_argument("-v", "--verbose", action="store_true", help="log at debug level")
    sub = parser.add_subparsers(dest="command", required=True)
    rep = sub.add_parser(
        "report", help="the paper-style figures of a run, or the map of a sweep directory"
    )
    rep.add_argument("run_dir", help="run directory or sweep directory written by sitl")
    rep.set_defaults(func=_report)
    ctl = sub.add_parser("control", help="the companion computer of one vessel")
    ctl.add_argument("config", help="scenario TOML file")
    ctl.add_argument("--vessel", type=int, required=True, help="vessel id in the scenario")
    ctl.add_argument("--connection", help="MAVLink connection string (default: the sim endpoint)")
    ctl.add_argument("--connect", action="append", help="Zenoh endpoint (repeatable)")
    ctl.add_argument("--prefix", help="Zenoh receive prefix ('' = direct keys)")
    ctl.add_argument("--signing-key", help="MAVLink 2 signing key file (64 hex digits)")
    ctl.add_argument("--zenoh-credentials", help="bus credentials file (user:password)")
    ctl.add_argument(
        "--lockstep",
        action="store_true",
        help="simulation only: run on the simulator's lockstep clock (sitl fleet --lockstep)",
    )
    ctl.add_argument(
        "--sample-log",
        metavar="FILE",
        help="append each control sample's timing to this CSV (a follower's: its ODOMETRY "
        "time, its leader state's stamp, the hold it assumed, the obstacle report it used)",
    )
    ctl.set_defaults(func=_control)
    dash = sub.add_parser("dashboard", help="live terminal view of the fleet (q quits)")
    dash.add_argument("config", help="scenario TOML file")
    dash.add_argument("--connect", action="append", help="Zenoh endpoint (repeatable)")
    dash.add_argument(
        "--mavlink",
        help="MAVLink stream to listen on (default udpin:<the scenario's gcs_output>; 'none')",
    )
    dash.add_argument(
        "--zenoh-credentials", help="bus credentials file (user:password; waited for)"
    )
    dash.add_argument("--export-svg", help="on exit, save the last frame as an SVG picture")
    dash.set_defaults(func=_dashboard)
    bus = sub.add_parser("bus", help="read the fleet's Zenoh bus")
    bus_sub = bus.add_subparsers(dest="bus_command", required=True)
    echo = bus_sub.add_parser("echo", help="print live samples as JSON lines")
    echo.add_argument("key", nargs="?", default="usv/**", help="key expression (usv/**)")
    echo.add_argument("--config", help="scenario TOML file: its [zenoh] connect")
    echo.add_argument("--connect", action="append", help="Zenoh endpoint (repeatable)")
    echo.add_argument("--count", type=int, help="stop after this many samples")
    echo.add_argument("--duration", type=float, help="stop after this many seconds")
    echo.add_argument("--zenoh-credentials", help="bus credentials file (user:password)")
    echo.set_defaults(func=_bus_echo)
    router = bus_sub.add_parser(
        "router", help="a companion host's Zenoh router, linked to the simulator's"
    )
    router.add_argument("config", help="scenario TOML file (its vessels, for access control)")
    router.add_argument("--listen", action="append", required=True, help="endpoint to serve")
    router.add_argument("--connect", action="append", help="another host's router (repeatable)")
    router.add_argument("--credentials", help="this router's own credentials file (relay)")
    router.add_argument(
        "--dictionary",
        help="the fleet's users file: admit only them, with the fleet's access control",
    )
    router.add_argument(
        "--upstream-interface",
        action="append",
        help="network interface of the link to the simulator's router (with --dictionary)",
    )
    router.set_defaults(func=_bus_router)
    sig = sub.add_parser("setup-signing", help="give a real autopilot a vessel's signing key")
    sig.add_argument("connection", help="MAVLink connection string (a trusted link, e.g. USB)")
    sig.add_argument("key_file", help="the vessel's key file (64 hex digits)")
    sig.add_argument("--target-sysid", type=int, required=True, help="the autopilot's sysid")
    sig.add_argument("--sysid", type=int, default=255, help="our sysid (a GCS id)")
    sig.add_argument("--compid", type=int, default=190, help="our component id")
    sig.set_defaults(func=_setup_signing)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    return run(build_parser(), argv)
