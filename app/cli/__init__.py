"""The ``motionstyle`` console command.

Each sub-command family lives in its own module exposing ``register(subparsers)``;
``COMMAND_MODULES`` lists them in the order they appear in ``--help``.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys

from app import __version__

COMMAND_MODULES: list[str] = [
    "app.cli.service_cmds",
    "app.cli.worker_cmd",
    "app.cli.transfer_cmd",
    "app.cli.motion_cmds",
    "app.cli.style_cmds",
    "app.cli.demo_cmd",
    "app.cli.import_cmd",
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="motionstyle",
        description="Learn motion style synthesis from Laban Effort ratings, and restyle motion.",
    )
    parser.add_argument("--version", action="version", version=f"motionstyle {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(asctime)s %(levelname)s %(name)s %(message)s",
    )
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    from app.cli.errors import UsageError
    from app.errors import AppError
    from app.motion.errors import MotionError

    try:
        return int(args.func(args) or 0)
    except (MotionError, AppError, UsageError, OSError) as exc:  # user errors, bad files
        print(f"motionstyle {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
