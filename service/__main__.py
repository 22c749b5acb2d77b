"""``python -m service serve | worker | migrate | run`` (the same as ``armopt ...``)."""

from __future__ import annotations

import argparse
import sys
from typing import cast

from service.cli import register


def main(argv: list[str] | None = None) -> int:
    """Parse ``argv`` and run the chosen subcommand; returns its exit code."""
    parser = argparse.ArgumentParser(prog="python -m service")
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    return cast("int", args.func(args))


if __name__ == "__main__":
    sys.exit(main())
