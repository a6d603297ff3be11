"""``motionstyle worker [--concurrency N] [--once]``: run job workers on the configured database."""

from __future__ import annotations

import argparse


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "worker",
        help="run job workers (claim, run and finish queued jobs)",
        description=(
            "Run job workers on MOTIONSTYLE_DATABASE_URL. Each worker is a process; start "
            "more on other machines with the same database URL to scale out."
        ),
    )
    parser.add_argument(
        "--concurrency",
        type=int,
        default=None,
        metavar="N",
        help="number of worker processes (default: MOTIONSTYLE_WORKER_CONCURRENCY or 1)",
    )
    parser.add_argument(
        "--once", action="store_true", help="run until no job is runnable, then exit"
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from app.settings import get_settings
    from worker.pool import run_workers

    settings = get_settings()
    concurrency = args.concurrency or settings.worker_concurrency
    if concurrency < 1:
        raise ValueError(f"--concurrency must be >= 1, got {concurrency}")
    return run_workers(settings, concurrency=concurrency, once=args.once)
