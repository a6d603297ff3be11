"""``motionstyle worker [--concurrency N] [--once]``: run job workers on the configured database."""

from __future__ import annotations

import argparse

from app.cli.errors import UsageError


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
    parser.add_argument(
        "--check",
        action="store_true",
        help="exit 0 when a live worker on this host has a recent heartbeat, else 1 "
        "(a container healthcheck)",
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from app.settings import get_settings
    from worker.pool import run_workers

    settings = get_settings()
    if args.check:
        return check_alive(settings)
    concurrency = args.concurrency or settings.worker_concurrency
    if concurrency < 1:
        raise UsageError(f"--concurrency must be >= 1, got {concurrency}")
    return run_workers(settings, concurrency=concurrency, once=args.once)


def check_alive(settings) -> int:
    """Healthcheck: 0 when a worker on this host sent a heartbeat recently, else 1."""
    import socket

    from app.db import build_session_factory, engine_from_settings
    from app.services.workers import list_workers

    engine = engine_from_settings(settings)
    try:
        with build_session_factory(engine)() as session:
            workers, _ = list_workers(session, settings, include_stopped=False)
    finally:
        engine.dispose()
    host = socket.gethostname()
    alive = [w for w in workers if w["alive"] and w["hostname"] == host]
    print(f"{len(alive)} live worker(s) on {host}")
    return 0 if alive else 1
