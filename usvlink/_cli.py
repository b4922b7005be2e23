"""What both command lines share: logging set-up and turning project errors into exit 2."""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence

from usvlink.errors import UsvlinkError


def run(parser: argparse.ArgumentParser, argv: Sequence[str] | None) -> int:
    """Parse, configure logging, dispatch to ``args.func``; errors print one line, exit 2."""
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    try:
        return int(args.func(args))
    except UsvlinkError as exc:
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{parser.prog}: interrupted", file=sys.stderr)
        return 130
