"""``usvlink``: the companion computer's command line."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from usvlink._cli import run


def _report(args: argparse.Namespace) -> int:
    from usvlink.report.figures import write_report

    for path in write_report(Path(args.run_dir)):
        print(path)
    return 0


def _control(args: argparse.Namespace) -> int:
    import signal

    from usvlink.bus.session import BusConfig, open_session
    from usvlink.companion import Companion
    from usvlink.mavlink.codec import MAV_COMP_ID_ONBOARD_COMPUTER
    from usvlink.mavlink.link import AutopilotLink
    from usvlink.scenario import load_scenario

    scenario = load_scenario(args.config)
    try:
        vessel = scenario.vessel(args.vessel)
    except KeyError:
        print(f"usvlink: error: no vessel {args.vessel} in {args.config}", file=sys.stderr)
        return 2
    mv = scenario.mavlink
    connection = args.connection or f"udpout:{mv.bind_host}:{scenario.mavlink_port(vessel.id)}"
    connect = tuple(args.connect) if args.connect else scenario.zenoh.connect
    prefix = (
        args.prefix
        if args.prefix is not None
        else scenario.companion.receive_prefix.format(id=vessel.id)
    )
    stop: list[int] = []

    def on_signal(signum: int, _frame: object) -> None:
        stop.append(signum)

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    with (
        AutopilotLink(
            connection,
            vessel.sysid,
            mv.companion_compid or MAV_COMP_ID_ONBOARD_COMPUTER,
            vessel.sysid,
        ) as link,  # fmt: skip
        open_session(BusConfig(mode="client", connect=connect)) as session,
    ):
        companion = Companion(scenario, vessel.id, link, session, prefix)
        try:
            companion.run(lambda: bool(stop))
        finally:
            companion.shutdown()
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="usvlink", description="USV formation companion")
    parser.add_argument("-v", "--verbose", action="store_true", help="log at debug level")
    sub = parser.add_subparsers(dest="command", required=True)
    rep = sub.add_parser("report", help="write the paper-style figures of a run directory")
    rep.add_argument("run_dir", help="run directory written by sitl")
    rep.set_defaults(func=_report)
    ctl = sub.add_parser("control", help="the companion computer of one vessel")
    ctl.add_argument("config", help="scenario TOML file")
    ctl.add_argument("--vessel", type=int, required=True, help="vessel id in the scenario")
    ctl.add_argument("--connection", help="MAVLink connection string (default: the sim endpoint)")
    ctl.add_argument("--connect", action="append", help="Zenoh endpoint (repeatable)")
    ctl.add_argument("--prefix", help="Zenoh receive prefix ('' = direct keys)")
    ctl.set_defaults(func=_control)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    return run(build_parser(), argv)
