"""Run N worker processes (``motionstyle worker --concurrency N``).

Processes, not threads: task functions are CPU-bound NumPy/numba work that holds the GIL for
long stretches, and a process that crashes or is killed loses only its own job (which its
lease returns to the queue). Each process builds its own engine from the database URL, exactly
as a worker on another machine would; nothing but the database is shared. More machines:
start ``motionstyle worker`` on each with the same ``MOTIONSTYLE_DATABASE_URL``.

SIGTERM / SIGINT to the supervisor are forwarded to every process; each finishes its current
job (or releases it after ``worker_shutdown_grace_s``) and exits.
"""

from __future__ import annotations

import logging
import multiprocessing
import signal
import threading
from collections.abc import Mapping
from typing import Any

from app.settings import Settings
from worker.loop import Worker

logger = logging.getLogger("worker")


def settings_values(settings: Settings) -> dict[str, Any]:
    """Settings as picklable keyword arguments (without the database URL)."""
    return settings.model_dump(exclude={"database_url"})


def check_schema(url: str) -> None:
    """Raise ValueError unless the database at ``url`` has the queue tables (is migrated)."""
    import sqlalchemy as sa

    from app.db import build_engine

    engine = build_engine(url)
    try:
        tables = set(sa.inspect(engine).get_table_names())
    finally:
        engine.dispose()
    missing = {"jobs", "worker_heartbeats", "scheduler_ticks"} - tables
    if missing:
        shown = sa.engine.make_url(url).render_as_string(hide_password=True)
        raise ValueError(
            f"the database {shown} lacks the tables {', '.join(sorted(missing))}; "
            "run `motionstyle db upgrade` first"
        )


def run_workers(
    settings: Settings,
    *,
    concurrency: int = 1,
    once: bool = False,
    tasks: Mapping[str, str] | None = None,
) -> int:
    """Run ``concurrency`` workers until they stop; returns 0, or 1 if a process failed."""
    if concurrency < 1:
        raise ValueError(f"concurrency must be >= 1, got {concurrency}")
    url = settings.resolved_database_url
    check_schema(url)
    if concurrency == 1:
        run_worker_process(
            url,
            settings_values(settings),
            tasks=tasks,
            once=once,
            grace_s=settings.worker_shutdown_grace_s,
        )
        return 0
    ctx = multiprocessing.get_context("spawn")
    procs = [
        ctx.Process(
            target=run_worker_process,
            args=(url, settings_values(settings)),
            kwargs={"tasks": tasks, "once": once, "grace_s": settings.worker_shutdown_grace_s},
            name=f"motionstyle-worker-{i}",
        )
        for i in range(concurrency)
    ]
    for p in procs:
        p.start()
    logger.info("started %d worker processes: %s", len(procs), [p.pid for p in procs])

    def forward(signum: int, _frame: Any) -> None:
        logger.info("signal %d: stopping %d worker processes", signum, len(procs))
        for p in procs:
            if p.is_alive() and p.pid is not None:
                p.terminate()  # SIGTERM: graceful stop in the child

    previous = {s: signal.signal(s, forward) for s in (signal.SIGTERM, signal.SIGINT)}
    try:
        for p in procs:
            p.join()
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    failed = [p.name for p in procs if p.exitcode not in (0, -signal.SIGTERM)]
    if failed:
        logger.error("worker processes exited with an error: %s", failed)
        return 1
    return 0


def install_signal_handlers(worker: Worker, *, grace_s: float) -> dict[int, Any]:
    """SIGTERM/SIGINT: finish the current job; after ``grace_s`` or a second signal, release it.

    Returns the previous handlers (for :func:`signal.signal`) so a caller can restore them.
    Only the main thread may install handlers; elsewhere this does nothing.
    """
    if threading.current_thread() is not threading.main_thread():
        return {}
    state = {"count": 0}

    def handler(signum: int, _frame: Any) -> None:
        state["count"] += 1
        if state["count"] == 1:
            logger.info("signal %d: finishing the current job, then stopping", signum)
            worker.request_stop()
            timer = threading.Timer(grace_s, worker.release_event.set)
            timer.daemon = True
            timer.start()
        else:
            logger.info("signal %d again: releasing the current job", signum)
            worker.request_stop(release=True)

    return {s: signal.signal(s, handler) for s in (signal.SIGTERM, signal.SIGINT)}


def run_worker_process(
    database_url: str,
    settings_values: Mapping[str, Any] | None = None,
    *,
    tasks: Mapping[str, str] | None = None,
    worker_id: str | None = None,
    once: bool = False,
    with_scheduler: bool = True,
    grace_s: float = 30.0,
) -> int:
    """Body of one worker process (picklable arguments only; used with ``spawn``).

    Builds its own engine, so it can run on another machine with the same arguments.
    """
    from app.db import build_engine, build_session_factory

    settings = Settings(**{**dict(settings_values or {}), "database_url": database_url})
    if not logging.getLogger().handlers:
        logging.basicConfig(
            level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s %(message)s"
        )
    engine = build_engine(settings.resolved_database_url)
    factory = build_session_factory(engine)
    scheduler = None
    if with_scheduler and not once:
        from worker.scheduler import RetrainScheduler

        scheduler = RetrainScheduler(factory, settings)
    worker = Worker(factory, settings, tasks=tasks, worker_id=worker_id, scheduler=scheduler)
    previous = install_signal_handlers(worker, grace_s=grace_s)
    try:
        return worker.drain() if once else worker.run_forever()
    finally:
        for signum, old_handler in previous.items():
            signal.signal(signum, old_handler)
        engine.dispose()
