"""The worker loop: claim a job, lease it with a heartbeat, run its task, finish it.

Claim
    One ``UPDATE jobs SET status='running' ... WHERE id = (SELECT id ... ORDER BY priority DESC,
    scheduled_at, id LIMIT 1) AND status='queued' RETURNING ...``. On PostgreSQL the sub-select
    carries ``FOR UPDATE SKIP LOCKED`` so concurrent workers never wait for, or double-claim, a
    row; on SQLite the statement itself is the single-writer claim (one writer at a time, the
    ``status='queued'`` guard re-checks the row). Each claim increments ``attempts``; the pair
    (``worker_id``, ``attempts``) is the lease token every later write is guarded by.
Lease
    A heartbeat thread extends ``lease_expires_at`` every ``heartbeat_interval_s`` and updates
    ``worker_heartbeats``. A worker that dies stops extending; :func:`sweep_expired_leases`
    (run by every worker between jobs) re-queues the job, or fails it when attempts are used up.
Completion
    The task's writes (through ``ctx.session``) and the job's ``succeeded`` row are committed in
    one transaction, guarded by the lease token: a worker that lost its lease commits nothing.
    A cancelled job's result is discarded the same way.
Failure
    :class:`worker.retry.RetryPolicy` decides between a later ``scheduled_at`` and ``failed``;
    the error type and message are kept on the row.

The queue operations themselves (claim, sweep, parent settlement) live in :mod:`worker.queue`.

Every log line carries the job id and task name (``extra={"job_id", "task"}``, also in the text).
"""

from __future__ import annotations

import logging
import os
import signal
import socket
import threading
import time
import traceback
from collections.abc import Callable, Mapping
from datetime import datetime, timedelta
from typing import Any

from sqlalchemy import select, update
from sqlalchemy.exc import SQLAlchemyError
from sqlalchemy.orm import Session, sessionmaker

from app.models.base import utcnow
from app.models.jobs import Job, WorkerHeartbeat
from app.services.jobs import (
    MAX_ERROR_CHARS,
    WAIT_FOR_CHILDREN,
    JobCancelled,
    JobReleased,
    TaskContext,
    cancel_tree,
)
from app.settings import Settings
from worker.queue import (
    ClaimedJob,
    claim_next,
    job_logger,
    lock_job,
    make_worker_id,
    settle_parent,
    sweep_expired_leases,
)
from worker.retry import RetryPolicy
from worker.tasks import TaskRegistry, TaskTarget

__all__ = [
    "ClaimedJob",
    "Heartbeat",
    "Worker",
    "claim_next",
    "drain",
    "install_signal_handlers",
    "run_worker_process",
    "sweep_expired_leases",
]

logger = logging.getLogger("worker")

JOBS = Job.__table__
HEARTBEATS = WorkerHeartbeat.__table__
SWEEP_INTERVAL_S = 1.0
HEARTBEAT_RETENTION = timedelta(days=1)  # rows of workers not seen for this long are removed
MAX_BACKOFF_S = 300.0


# --------------------------------------------------------------------------- heartbeat


class Heartbeat(threading.Thread):
    """Keep this worker's ``worker_heartbeats`` row and its current job's lease fresh."""

    def __init__(self, worker: Worker) -> None:
        super().__init__(name=f"heartbeat-{worker.worker_id}", daemon=True)
        self.worker = worker
        self._stop_event = threading.Event()
        self._lock = threading.Lock()
        self._current: tuple[ClaimedJob, TaskContext] | None = None

    def set_current(self, job: ClaimedJob | None, ctx: TaskContext | None = None) -> None:
        with self._lock:
            self._current = (job, ctx) if job is not None and ctx is not None else None

    def stop(self) -> None:
        self._stop_event.set()

    def run(self) -> None:
        interval = self.worker.settings.heartbeat_interval_s
        while not self._stop_event.wait(interval):
            try:
                self.beat()
            except SQLAlchemyError as exc:
                logger.warning("heartbeat of %s failed (%s); retrying", self.worker.worker_id, exc)
            except Exception:  # noqa: BLE001 - the thread must keep the lease alive
                logger.exception("heartbeat of %s failed; retrying", self.worker.worker_id)

    def beat(self) -> None:
        """Extend the lease of the current job and record that this worker is alive."""
        with self._lock:
            current = self._current
        now = utcnow()
        w = self.worker
        with w.session_factory() as session:
            conn = session.connection()
            sqlite = conn.dialect.name == "sqlite"
            if sqlite:  # never wait long on a task holding the write lock
                conn.exec_driver_sql("PRAGMA busy_timeout=2000")
            try:
                if current is not None:
                    job, ctx = current
                    row = conn.execute(
                        update(JOBS)
                        .where(
                            JOBS.c.id == job.id,
                            JOBS.c.status == "running",
                            JOBS.c.worker_id == w.worker_id,
                            JOBS.c.attempts == job.attempts,
                        )
                        .values(lease_expires_at=now + timedelta(seconds=w.settings.lease_s))
                        .returning(JOBS.c.cancel_requested)
                    ).first()
                    if row is None:
                        ctx.mark_lost()
                    elif row.cancel_requested:
                        ctx.mark_cancel_requested()
                w._write_heartbeat(conn, now, current[0].id if current else None)
            finally:
                if sqlite:
                    conn.exec_driver_sql("PRAGMA busy_timeout=30000")
            session.commit()


# --------------------------------------------------------------------------- the worker


class Worker:
    """One worker: claims and runs jobs one at a time.

    Parameters
    ----------
    session_factory : sessionmaker
        Builds sessions on the queue database.
    settings : Settings
        ``lease_s``, ``heartbeat_interval_s``, ``retry_backoff_s``, ``worker_poll_interval_s``.
    tasks : TaskRegistry or mapping, optional
        Task functions; a mapping is added to the built-in tasks.
    worker_id : str, optional
    scheduler : object with ``tick()``, optional
        Called between jobs (see :mod:`worker.scheduler`).
    """

    def __init__(
        self,
        session_factory: sessionmaker[Session],
        settings: Settings,
        *,
        tasks: TaskRegistry | Mapping[str, TaskTarget] | None = None,
        worker_id: str | None = None,
        scheduler: Any = None,
        policy: RetryPolicy | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.session_factory = session_factory
        self.settings = settings
        self.tasks = tasks if isinstance(tasks, TaskRegistry) else TaskRegistry(tasks)
        self.worker_id = worker_id or make_worker_id()
        self.scheduler = scheduler
        self.policy = policy or RetryPolicy(
            max_attempts=settings.max_attempts,
            backoff_s=settings.retry_backoff_s,
            max_backoff_s=max(MAX_BACKOFF_S, settings.retry_backoff_s),
        )
        self.stop_event = threading.Event()  # finish the current job, then stop
        self.release_event = threading.Event()  # give the current job back now
        self._clock = clock
        self._last_sweep: float | None = None
        self._heartbeat: Heartbeat | None = None
        self._state = "idle"
        self.processed = 0

    # -- life cycle ---------------------------------------------------------------------------

    def start(self) -> None:
        """Register the heartbeat row and start the heartbeat thread."""
        now = utcnow()
        with self.session_factory() as session:
            session.execute(
                HEARTBEATS.delete().where(HEARTBEATS.c.last_seen_at < now - HEARTBEAT_RETENTION)
            )
            session.merge(
                WorkerHeartbeat(
                    worker_id=self.worker_id,
                    hostname=socket.gethostname()[:255],
                    pid=os.getpid(),
                    started_at=now,
                    last_seen_at=now,
                    current_job_id=None,
                    state="idle",
                )
            )
            session.commit()
        if self._heartbeat is None:
            self._heartbeat = Heartbeat(self)
            self._heartbeat.start()
        logger.info("worker %s started", self.worker_id)

    def close(self) -> None:
        """Stop the heartbeat thread and mark the worker ``stopped``."""
        if self._heartbeat is not None:
            self._heartbeat.stop()
            self._heartbeat.join(timeout=5)
            self._heartbeat = None
        self._state = "stopped"
        self._report_state(None)
        logger.info("worker %s stopped after %d jobs", self.worker_id, self.processed)

    def _report_state(self, current_job_id: int | None) -> None:
        """Write this worker's state to its heartbeat row now, not at the next beat (so the
        jobs page never shows a finished job next to a worker still busy with it)."""
        try:
            with self.session_factory() as session:
                self._write_heartbeat(session.connection(), utcnow(), current_job_id)
                session.commit()
        except SQLAlchemyError as exc:
            logger.warning("could not record worker %s as %s (%s)", self.worker_id,
                           self._state, exc)

    def request_stop(self, *, release: bool = False) -> None:
        """Stop after the current job; with ``release`` also give the current job back."""
        self.stop_event.set()
        if release:
            self.release_event.set()

    def _write_heartbeat(self, conn: Any, now: datetime, current_job_id: int | None) -> None:
        state = "stopping" if self.stop_event.is_set() and self._state != "stopped" else self._state
        res = conn.execute(
            update(HEARTBEATS)
            .where(HEARTBEATS.c.worker_id == self.worker_id)
            .values(last_seen_at=now, current_job_id=current_job_id, state=state)
        )
        if res.rowcount == 0:
            conn.execute(
                HEARTBEATS.insert().values(
                    worker_id=self.worker_id,
                    hostname=socket.gethostname()[:255],
                    pid=os.getpid(),
                    started_at=now,
                    last_seen_at=now,
                    current_job_id=current_job_id,
                    state=state,
                )
            )

    # -- loop ---------------------------------------------------------------------------------

    def run_forever(self) -> int:
        """Run jobs until :meth:`request_stop`; returns the number of jobs processed."""
        self.start()
        try:
            while not self.stop_event.is_set():
                try:
                    worked = self.run_once()
                except SQLAlchemyError:
                    logger.exception("database error in worker loop; backing off")
                    worked = False
                if not worked:
                    self.stop_event.wait(self.settings.worker_poll_interval_s)
        finally:
            self.close()
        return self.processed

    def drain(self, *, max_jobs: int | None = None) -> int:
        """Run jobs until none is runnable now (or ``max_jobs`` ran); returns how many ran."""
        self.start()
        try:
            ran = 0
            while (max_jobs is None or ran < max_jobs) and not self.stop_event.is_set():
                if not self.run_once(sweep_always=True):
                    break
                ran += 1
            return ran
        finally:
            self.close()

    def run_once(self, *, sweep_always: bool = False) -> bool:
        """Sweep expired leases (throttled), tick the scheduler, claim and run one job."""
        now_m = self._clock()
        if sweep_always or self._last_sweep is None or now_m - self._last_sweep >= SWEEP_INTERVAL_S:
            self._last_sweep = now_m
            sweep_expired_leases(self.session_factory)
            if self.scheduler is not None:
                try:
                    self.scheduler.tick()
                except Exception:  # noqa: BLE001 - a scheduling fault must not stop the jobs
                    logger.exception("scheduler tick failed")
        with self.session_factory() as session:
            job = claim_next(session, self.worker_id, self.settings.lease_s)
        if job is None:
            return False
        self.run_job(job)
        self.processed += 1
        return True

    # -- one job ------------------------------------------------------------------------------

    def run_job(self, job: ClaimedJob) -> str:
        """Run a claimed job to its next state; returns that state (or ``"lost"``)."""
        log = job_logger(job.id, job.kind)
        log.info("attempt %d/%d started by %s", job.attempts, job.max_attempts, self.worker_id)
        started = time.perf_counter()
        session = self.session_factory()
        ctx = TaskContext(
            session=session,
            settings=self.settings,
            job_id=job.id,
            kind=job.kind,
            payload=job.payload,
            session_factory=self.session_factory,
            worker_id=self.worker_id,
            attempt=job.attempts,
            priority=job.priority,
            created_by_id=job.created_by_id,
            stop_event=self.release_event,
        )
        self._state = "busy"
        if self._heartbeat is not None:
            self._heartbeat.set_current(job, ctx)
            self._report_state(job.id)
        outcome = "lost"
        try:
            try:
                fn = self.tasks.resolve(job.kind)
                result = fn(ctx, job.payload)
                if ctx.lost:
                    raise JobReleased(f"job {job.id}: lease lost while running")
                outcome = self._complete(session, job, ctx, result)
            except JobCancelled:
                session.rollback()
                outcome = self._finish_cancelled(job)
            except JobReleased as exc:
                session.rollback()
                outcome = self._release(job, str(exc), lost=ctx.lost)
            except Exception as exc:  # noqa: BLE001 - every task failure is recorded on the job
                session.rollback()
                outcome = self._fail(job, exc)
        finally:
            session.close()
            self._state = "idle"
            if self._heartbeat is not None:
                self._heartbeat.set_current(None)
                if outcome not in ("succeeded", "waiting"):  # those wrote it with the job
                    self._report_state(None)
        log.info("-> %s in %.3f s", outcome, time.perf_counter() - started)
        return outcome

    def _guard(self, job: ClaimedJob) -> list[Any]:
        return [
            JOBS.c.id == job.id,
            JOBS.c.status == "running",
            JOBS.c.worker_id == self.worker_id,
            JOBS.c.attempts == job.attempts,
        ]

    def _complete(self, session: Session, job: ClaimedJob, ctx: TaskContext, result: Any) -> str:
        now = utcnow()
        if result is WAIT_FOR_CHILDREN:
            if not ctx.spawned:
                raise TypeError(
                    f"task {job.kind} returned WAIT_FOR_CHILDREN without spawning children"
                )
            values: dict[str, Any] = dict(
                status="waiting",
                lease_expires_at=None,
                worker_id=None,
                message=f"waiting for {len(ctx.spawned)} child jobs",
            )
        else:
            if result is None:
                result = {}
            if not isinstance(result, dict):
                raise TypeError(
                    f"task {job.kind} returned {type(result).__name__}, expected a dict"
                )
            values = dict(
                status="succeeded",
                result=result,
                progress=1.0,
                finished_at=now,
                lease_expires_at=None,
                error_type=None,
                error=None,
                message=ctx.last_progress[1] or "done",
            )
        if job.parent_id is not None:
            lock_job(session, job.parent_id)
        res = session.execute(
            update(JOBS)
            .where(*self._guard(job), JOBS.c.cancel_requested.is_(False))
            .values(**values)
        )
        if res.rowcount != 1:
            session.rollback()
            return self._after_lost_completion(job)
        if values["status"] == "succeeded" and job.parent_id is not None:
            settle_parent(session, job.parent_id, now)
        if self._heartbeat is not None:  # free in the same commit that finishes the job
            self._state = "idle"
            self._write_heartbeat(session.connection(), now, None)
        session.commit()
        return values["status"]

    def _after_lost_completion(self, job: ClaimedJob) -> str:
        """The guarded completion matched nothing: cancelled, or the lease changed hands."""
        with self.session_factory() as session:
            row = session.execute(select(JOBS.c.cancel_requested).where(*self._guard(job))).first()
        if row is not None and row.cancel_requested:
            return self._finish_cancelled(job)
        job_logger(job.id, job.kind).warning("lease lost before completion; result discarded")
        return "lost"

    def _finish_cancelled(self, job: ClaimedJob) -> str:
        now = utcnow()
        with self.session_factory() as session:
            if job.parent_id is not None:
                lock_job(session, job.parent_id)
            res = session.execute(
                update(JOBS)
                .where(*self._guard(job))
                .values(
                    status="cancelled",
                    finished_at=now,
                    lease_expires_at=None,
                    result=None,
                    message="cancelled while running; result discarded",
                )
            )
            if res.rowcount != 1:
                session.rollback()
                return "lost"
            # children it may have spawned in an earlier call
            kids = list(
                session.scalars(
                    select(JOBS.c.id).where(
                        JOBS.c.parent_id == job.id,
                        JOBS.c.status.in_(("queued", "running", "waiting")),
                    )
                )
            )
            if kids:
                cancel_tree(session, kids, now, reason=f"cancelled: parent {job.id} cancelled")
            if job.parent_id is not None:
                settle_parent(session, job.parent_id, now)
            session.commit()
        return "cancelled"

    def _release(self, job: ClaimedJob, reason: str, *, lost: bool) -> str:
        log = job_logger(job.id, job.kind)
        if lost:
            log.warning("%s; nothing written", reason)
            return "lost"
        with self.session_factory() as session:
            res = session.execute(
                update(JOBS)
                .where(*self._guard(job))
                .values(
                    status="queued",
                    worker_id=None,
                    lease_expires_at=None,
                    attempts=JOBS.c.attempts - 1,  # a release is not a failed attempt
                    scheduled_at=utcnow(),
                    message=f"released by {self.worker_id} on shutdown",
                )
            )
            session.commit()
        log.info("released on shutdown")
        return "queued" if res.rowcount == 1 else "lost"

    def _fail(self, job: ClaimedJob, exc: BaseException) -> str:
        log = job_logger(job.id, job.kind)
        now = utcnow()
        error_type = type(exc).__name__
        error = (str(exc) or repr(exc))[:MAX_ERROR_CHARS]
        retry_at = self.policy.next_attempt_at(
            job.attempts, now, exc, max_attempts=job.max_attempts
        )
        with self.session_factory() as session:
            if retry_at is not None:
                values: dict[str, Any] = dict(
                    status="queued",
                    worker_id=None,
                    lease_expires_at=None,
                    scheduled_at=retry_at,
                    error_type=error_type,
                    error=error,
                    message=f"attempt {job.attempts} failed ({error_type}); retrying",
                )
            else:
                values = dict(
                    status="failed",
                    finished_at=now,
                    lease_expires_at=None,
                    error_type=error_type,
                    error=error,
                    message=f"failed after {job.attempts} attempt(s)",
                )
                if job.parent_id is not None:
                    lock_job(session, job.parent_id)
            res = session.execute(update(JOBS).where(*self._guard(job)).values(**values))
            if res.rowcount != 1:
                session.rollback()
                log.warning("failure not recorded: lease lost (%s: %s)", error_type, error)
                return "lost"
            if retry_at is None and job.parent_id is not None:
                settle_parent(session, job.parent_id, now)
            session.commit()
        if retry_at is None:
            log.error(
                "failed for good: %s: %s\n%s",
                error_type,
                error,
                "".join(traceback.format_exception(exc)).rstrip(),
            )
            return "failed"
        log.warning(
            "attempt %d failed (%s: %s); retry at %s",
            job.attempts,
            error_type,
            error,
            retry_at.isoformat(),
        )
        return "queued"


# --------------------------------------------------------------------------- entry points


def drain(
    session_factory: sessionmaker[Session],
    settings: Settings,
    *,
    max_jobs: int | None = None,
    tasks: TaskRegistry | Mapping[str, TaskTarget] | None = None,
    worker_id: str | None = None,
) -> int:
    """Run jobs in this thread until none is runnable now; returns how many ran.

    Deterministic (one worker, priority order, no timers), for tests and ``--once``. Jobs
    scheduled in the future (retry backoff) are left for later.
    """
    worker = Worker(session_factory, settings, tasks=tasks, worker_id=worker_id)
    return worker.drain(max_jobs=max_jobs)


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
