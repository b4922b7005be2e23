"""``usvlink``: the companion computer's command line."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

from usvlink._cli import run


def _report(args: argparse.Namespace) -> int:
    from usvlink.report.figures import write_report

    for path in write_report(Path(args.run_dir)):
        print(path)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="usvlink", description="USV formation companion")
    parser.add_argument("-v", "--verbose", action="store_true", help="log at debug level")
    sub = parser.add_subparsers(dest="command", required=True)
    rep = sub.add_parser("report", help="write the paper-style figures of a run directory")
    rep.add_argument("run_dir", help="run directory written by sitl")
    rep.set_defaults(func=_report)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    return run(build_parser(), argv)
