"""The worker loop: claim a job, run its task with a lease, record the outcome.

Every state change of a job is a function of :mod:`app.services.jobs` (claim, lease, progress,
completion, failure, release, cancellation, sweep), guarded by the job's lease; this module
only decides which one to call:

- between jobs: sweep expired leases (throttled), tick the scheduler, claim the next job;
- idle: wait for a wake-up (:mod:`worker.wakeup`: LISTEN/NOTIFY on PostgreSQL, an in-process
  event, or the poll interval);
- a job: validate its payload (:func:`app.schemas.tasks.parse_payload`), call its task with a
  :class:`worker.context.JobContext`, then complete it (the task's writes commit with the
  completion), fail it (:class:`worker.retry.RetryPolicy` decides retry or ``failed``),
  release it (shutdown) or finish it as cancelled.

Every log line carries the job id and task name (``extra={"job_id", "task"}``, also in the text).
"""

from __future__ import annotations

import logging
import os
import secrets
import socket
import threading
import time
import traceback
from collections.abc import Callable, Mapping
from datetime import datetime
from typing import Any

from sqlalchemy.exc import SQLAlchemyError
from sqlalchemy.orm import Session, sessionmaker

from app.schemas.tasks import parse_payload
from app.services import jobs
from app.services.job_types import ClaimedJob, JobCancelled, JobReleased, job_logger
from app.services.workers import register_worker, write_worker_state
from app.settings import Settings
from app.tables.base import utcnow
from worker.context import JobContext
from worker.heartbeat import Heartbeat
from worker.retry import RetryPolicy
from worker.tasks import TaskRegistry, TaskTarget
from worker.wakeup import PollingWakeup, make_wakeup

logger = logging.getLogger("worker")

SWEEP_INTERVAL_S = 1.0
MAX_BACKOFF_S = 300.0


def make_worker_id() -> str:
    return f"{socket.gethostname()[:80]}:{os.getpid()}:{secrets.token_hex(3)}"


class Worker:
    """One worker: claims and runs jobs one at a time.

    Parameters
    ----------
    session_factory : sessionmaker
        Builds sessions on the queue database.
    settings : Settings
        ``lease_s``, ``heartbeat_interval_s``, ``retry_backoff_s``, ``worker_poll_interval_s``,
        ``worker_wakeup``.
    tasks : TaskRegistry or mapping, optional
        Task functions; a mapping is added to the built-in tasks.
    worker_id : str, optional
    scheduler : object with ``tick()``, optional
        Called between jobs (see :mod:`worker.scheduler`).
    in_process : bool
        The worker shares its session factory with the API (wake on its commits).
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
        in_process: bool = False,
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
        self.in_process = in_process
        self._clock = clock
        self._last_sweep: float | None = None
        self._heartbeat: Heartbeat | None = None
        self._wakeup: PollingWakeup | None = None
        self._state = "idle"
        self.processed = 0

    # -- life cycle ---------------------------------------------------------------------------

    def start(self) -> None:
        """Register the heartbeat row and start the heartbeat thread."""
        with self.session_factory() as session:
            register_worker(session, self.worker_id, utcnow())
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
        if self._wakeup is not None:
            self._wakeup.close()
            self._wakeup = None
        self._state = "stopped"
        self._report_state(None)
        logger.info("worker %s stopped after %d jobs", self.worker_id, self.processed)

    def write_state(self, conn: Any, now: datetime, current_job_id: int | None) -> None:
        """This worker's heartbeat row, on ``conn`` (the caller commits)."""
        state = "stopping" if self.stop_event.is_set() and self._state != "stopped" else self._state
        write_worker_state(conn, self.worker_id, now, state, current_job_id)

    def _report_state(self, current_job_id: int | None) -> None:
        """Write this worker's state to its row now, not at the next beat (so the jobs page
        never shows a finished job next to a worker still busy with it)."""
        try:
            with self.session_factory() as session:
                self.write_state(session.connection(), utcnow(), current_job_id)
                session.commit()
        except SQLAlchemyError as exc:
            logger.warning("could not record worker %s as %s (%s)", self.worker_id,
                           self._state, exc)

    def request_stop(self, *, release: bool = False) -> None:
        """Stop after the current job; with ``release`` also give the current job back."""
        self.stop_event.set()
        if release:
            self.release_event.set()

    # -- loop ---------------------------------------------------------------------------------

    def run_forever(self) -> int:
        """Run jobs until :meth:`request_stop`; returns the number of jobs processed."""
        self.start()
        self._wakeup = make_wakeup(
            self.stop_event, self.session_factory, enabled=self.settings.worker_wakeup,
            in_process=self.in_process,
        )
        try:
            while not self.stop_event.is_set():
                try:
                    worked = self.run_once()
                except SQLAlchemyError:
                    logger.exception("database error in worker loop; backing off")
                    worked = False
                if not worked:
                    self._wakeup.wait(self.settings.worker_poll_interval_s)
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
            jobs.sweep_expired_leases(self.session_factory)
            if self.scheduler is not None:
                try:
                    self.scheduler.tick()
                except Exception:  # noqa: BLE001 - a scheduling fault must not stop the jobs
                    logger.exception("scheduler tick failed")
        with self.session_factory() as session:
            job = jobs.claim_next(session, self.worker_id, self.settings.lease_s)
        if job is None:
            return False
        self.run_job(job)
        self.processed += 1
        return True

    # -- one job ------------------------------------------------------------------------------

    def run_job(self, job: ClaimedJob) -> str:
        """Run a claimed job to its next state; returns that state (or ``"lost"``)."""
        log = job_logger(job.id, job.kind)
        log.info("attempt %d/%d started by %s", job.attempts, job.max_attempts, job.worker_id)
        started = time.perf_counter()
        session = self.session_factory()
        ctx = JobContext(
            session=session,
            settings=self.settings,
            job=job,
            session_factory=self.session_factory,
            stop_event=self.release_event,
        )
        self._state = "busy"
        if self._heartbeat is not None:
            self._heartbeat.set_current(ctx)
            self._report_state(job.id)
        outcome = "lost"
        try:
            try:
                fn = self.tasks.resolve(job.kind)
                result = fn(ctx, self._payload(job))
                if ctx.lost:
                    raise JobReleased(f"job {job.id}: lease lost while running")
                outcome = jobs.complete_job(
                    session, job, result, spawned=len(ctx.spawned),
                    message=ctx.last_progress[1], before_commit=self._freed,
                )
            except JobCancelled:
                session.rollback()
                outcome = jobs.finish_cancelled(session, job)
            except JobReleased as exc:
                session.rollback()
                outcome = self._release(session, job, str(exc), lost=ctx.lost)
            except Exception as exc:  # noqa: BLE001 - every task failure is recorded on the job
                session.rollback()
                outcome = self._fail(session, job, exc)
        finally:
            session.close()
            self._state = "idle"
            if self._heartbeat is not None:
                self._heartbeat.set_current(None)
                if outcome not in ("succeeded", "waiting"):  # those wrote it with the job
                    self._report_state(None)
        log.info("-> %s in %.3f s", outcome, time.perf_counter() - started)
        return outcome

    @staticmethod
    def _payload(job: ClaimedJob) -> Any:
        """The task's argument: its validated payload model (a dict for a task without one)."""
        return parse_payload(job.kind, job.payload)

    def _freed(self, conn: Any, now: datetime) -> None:
        """In the completing transaction: this worker is free again."""
        if self._heartbeat is not None:
            self._state = "idle"
            self.write_state(conn, now, None)

    def _release(self, session: Session, job: ClaimedJob, reason: str, *, lost: bool) -> str:
        log = job_logger(job.id, job.kind)
        if lost:
            log.warning("%s; nothing written", reason)
            return "lost"
        outcome = jobs.release_job(session, job, f"released by {job.worker_id} on shutdown")
        log.info("released on shutdown")
        return outcome

    def _fail(self, session: Session, job: ClaimedJob, exc: BaseException) -> str:
        log = job_logger(job.id, job.kind)
        retry_at = self.policy.next_attempt_at(
            job.attempts, utcnow(), exc, max_attempts=job.max_attempts
        )
        outcome = jobs.fail_job(session, job, exc, retry_at)
        error = f"{type(exc).__name__}: {str(exc) or repr(exc)}"
        if outcome == "failed":
            log.error(
                "failed for good: %s\n%s",
                error,
                "".join(traceback.format_exception(exc)).rstrip(),
            )
        elif outcome == "queued":
            log.warning(
                "attempt %d failed (%s); retry at %s",
                job.attempts,
                error,
                retry_at.isoformat() if retry_at is not None else "now",
            )
        return outcome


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
