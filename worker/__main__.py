"""``python -m worker [--concurrency N] [--once]``: settings from the environment, then the loop."""

from __future__ import annotations

import argparse
import logging

from app.settings import get_settings
from worker.pool import run_workers


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m worker", description="Run job workers.")
    parser.add_argument("--concurrency", type=int, default=None, help="worker processes")
    parser.add_argument("--once", action="store_true", help="drain the queue, then exit")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s %(message)s")
    settings = get_settings()
    concurrency = args.concurrency or settings.worker_concurrency
    return run_workers(settings, concurrency=concurrency, once=args.once)


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
