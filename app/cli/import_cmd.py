"""``motionstyle import DIR``: every BVH file below DIR becomes a take (in-process, the same
service as the ``library.import`` job), with a progress bar on a terminal and a summary."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import TextIO

from app.cli.errors import UsageError

BAR_WIDTH = 30
PLAIN_STEP = 0.1  # without a terminal: a line each tenth of the files
SHOWN_MAX = 20  # failures and unmatched files printed (all are counted)


class ProgressBar:
    """``progress(done, total)`` drawn on ``stream``: a redrawn bar on a terminal, plain
    lines (one per ``PLAIN_STEP`` of the files, and the last) otherwise."""

    def __init__(self, stream: TextIO) -> None:
        self.stream = stream
        self.tty = stream.isatty()
        self.started = time.monotonic()
        self.next_plain = 0.0

    def __call__(self, done: int, total: int) -> None:
        fraction = done / total if total else 1.0
        elapsed = time.monotonic() - self.started
        rate = f"{done / elapsed:.0f} files/s" if elapsed > 0 and done else ""
        if self.tty:
            filled = int(round(fraction * BAR_WIDTH))
            bar = "#" * filled + "-" * (BAR_WIDTH - filled)
            self.stream.write(f"\r[{bar}] {done}/{total} files {rate}  ")
            if done >= total:
                self.stream.write("\n")
        elif fraction >= self.next_plain or done >= total:
            self.stream.write(f"imported {done}/{total} files {rate}\n".replace(" \n", "\n"))
            self.next_plain = fraction + PLAIN_STEP
        self.stream.flush()


def _summary(result, out: TextIO) -> None:
    print(
        f"{result.directory}: {result.found} BVH files, {result.imported} imported"
        f" ({result.changed} changed since an earlier import), {result.skipped} already"
        f" imported, {result.failed} failed",
        file=out,
    )
    for g in result.skeletons:
        print(f"skeleton {g.skeleton_id}: {g.takes} takes, {g.n_joints} joints", file=out)
    if result.actions:
        actions = ", ".join(f"{a} {n}" for a, n in result.actions.items())
        print(f"actions: {actions}", file=out)
    if result.unmatched:
        shown = ", ".join(result.unmatched_files[:SHOWN_MAX])
        more = "" if result.unmatched <= SHOWN_MAX else f" and {result.unmatched - SHOWN_MAX} more"
        print(f"no action for {result.unmatched} files: {shown}{more}", file=out)
    for f in result.failures[:SHOWN_MAX]:
        print(f"failed: {f.path}: {f.error}", file=out)
    if result.failed > SHOWN_MAX:
        print(f"... and {result.failed - SHOWN_MAX} more failures", file=out)


def _import(args: argparse.Namespace) -> int:
    from app.db import build_engine, build_session_factory
    from app.migrate import migrate
    from app.services.library import ActionRule, import_library, parse_limits
    from app.settings import Settings, get_settings

    directory = Path(args.directory)
    if not directory.is_dir():
        raise UsageError(f"{directory} is not a directory")
    csv_path = None if args.actions_csv is None else Path(args.actions_csv)
    rule = ActionRule.build(action_regex=args.action_regex, actions_csv=csv_path)
    settings = get_settings() if args.database is None else Settings(database_url=args.database)
    if settings.is_sqlite:
        settings.var_dir.mkdir(parents=True, exist_ok=True)
    url = settings.resolved_database_url
    migrate(url)
    engine = build_engine(url)
    try:
        with build_session_factory(engine)() as session:
            result = import_library(
                session, directory, rule=rule, limits=parse_limits(settings),
                batch_files=args.batch_size, progress=ProgressBar(sys.stderr),
            )
    finally:
        engine.dispose()
    _summary(result, sys.stdout)
    return 1 if result.imported + result.skipped == 0 else 0  # no file of DIR is stored


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "import",
        help="import every BVH file below a directory as takes (resumable)",
        description="Import every *.bvh below DIR as a take. A second run adds only the "
        "files not imported yet. Exit status 1 when no file of DIR could be imported (none "
        "found, or all failed), 2 for bad arguments.",
    )
    p.add_argument("directory", metavar="DIR")
    source = p.add_mutually_exclusive_group()
    source.add_argument(
        "--action-regex", metavar="R",
        help="regex searched in each file's path below DIR; its group (?P<action>...) "
        "names the action, an optional (?P<performer>...) the performer",
    )
    source.add_argument(
        "--actions-csv", metavar="F", help="a CSV file,action (paths relative to DIR)"
    )
    p.add_argument("--database", metavar="URL", help="database URL (default from settings)")
    p.add_argument("--batch-size", type=int, default=50, metavar="N",
                   help="files stored per transaction (default 50)")
    p.set_defaults(func=_import)
