"""``python -m thermalsim.calibrate [options]``: the calibrate subcommand on its own.

Same options as ``thermalsim calibrate`` plus ``--log-level`` (default INFO, so the log says
what is happening).
"""
from __future__ import annotations

import argparse
import logging
import sys

from thermalsim.calibrate.cli import add_parser


def main(argv: list[str] | None = None) -> int:
    """Parse ``argv`` (default sys.argv[1:]; a leading 'calibrate' is optional) and run."""
    parser = argparse.ArgumentParser(prog="python -m thermalsim.calibrate")
    sub = parser.add_subparsers(dest="command", required=True)
    c = add_parser(sub)
    c.add_argument("--log-level", default="INFO", help="logging level (default INFO)")
    args_list = list(sys.argv[1:] if argv is None else argv)
    if args_list[:1] != ["calibrate"]:
        args_list = ["calibrate"] + args_list
    args = parser.parse_args(args_list)
    logging.basicConfig(level=getattr(logging, str(args.log_level).upper(), logging.INFO),
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
