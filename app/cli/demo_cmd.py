"""``motionstyle demo [--reset] [--run-jobs]``: store (or rebuild) the generated demo corpus."""

from __future__ import annotations

import argparse
import logging

from app.settings import get_settings

logger = logging.getLogger(__name__)


def _demo(args: argparse.Namespace) -> int:
    from app.db import build_session_factory, engine_from_settings
    from app.migrate import migrate
    from app.services.demo import reset_demo, seed_demo

    settings = get_settings()
    migrate(settings.resolved_database_url)
    engine = engine_from_settings(settings)
    try:
        factory = build_session_factory(engine)
        if args.reset:
            out = reset_demo(factory, settings)
            removed, seeded = out["removed"], out["seeded"]
            print(
                f"removed {removed['takes']} takes, {removed['fragments']} fragments, "
                f"{removed['blends']} blends and {removed['models']} models of the old demo"
            )
        else:
            with factory() as session:
                seeded = seed_demo(session)
        print(
            f"demo corpus: {seeded['takes']} takes, {seeded['fragments']} fragments and "
            f"{seeded['estimates']} Effort estimates stored ({seeded['skipped']} already there)"
        )
        if seeded["job_id"] is None:
            print("nothing new to prepare")
        elif args.run_jobs:
            from worker.loop import drain

            ran = drain(factory, settings)
            print(f"ran {ran} job(s): matching, blends and a first model are ready")
        else:
            print(
                f"queued job {seeded['job_id']} (matching, blends, first model); "
                "`motionstyle serve` or `motionstyle worker` runs it"
            )
    finally:
        engine.dispose()
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    demo = subparsers.add_parser(
        "demo", help="store the generated demo corpus (12 performers x 5 actions)"
    )
    demo.add_argument(
        "--reset", action="store_true",
        help="delete the demo corpus and everything derived from it, then store it again",
    )
    demo.add_argument(
        "--run-jobs", action="store_true",
        help="run the preparation job (matching, blends, training) now instead of in a worker",
    )
    demo.set_defaults(func=_demo)
