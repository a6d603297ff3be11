"""The durable job queue: enqueue, read, cancel, and the context a task function receives.

Writing a task
--------------
A task is a plain function ``fn(ctx: TaskContext, payload: dict) -> dict`` registered by name
in :mod:`worker.tasks`. It does its database work through ``ctx.session`` (a fresh session
for this job) and should **not** commit: the worker commits the task's writes together with
the job's completion in one transaction, so a job whose lease was lost, or that was cancelled
while running, leaves nothing behind. (A task that must commit part-way, e.g. to free memory,
may do so; it must then be idempotent, which every task has to be anyway because a crashed
attempt is run again.) The returned dict is stored as ``jobs.result``.

- ``ctx.progress(fraction, message)`` records progress (0..1) in a separate short transaction,
  so the API sees it while the job runs; calls are throttled, call it as often as you like.
- ``ctx.check_cancelled()`` raises :class:`JobCancelled` when someone asked to cancel the job
  (or :class:`JobReleased` when the worker is shutting down or lost the lease). Call it between
  units of work; the worker then rolls back the task's writes.

Parent / children (chunked scale-out work)
------------------------------------------
Work that splits into independent chunks runs as one parent job plus child jobs that any
worker may claim in parallel::

    def build_matrix(ctx: TaskContext, payload: dict) -> dict:
        if not ctx.resumed:                                   # first call: fan out
            chunks = [{"rows": [i, min(i + 64, n)]} for i in range(0, n, 64)]
            ctx.spawn_children("matching.ssd_chunk", chunks)
            return WAIT_FOR_CHILDREN
        parts = ctx.children_results()                        # second call: fan in
        return {"n_chunks": len(parts), ...}

1. ``ctx.spawn_children(kind, payloads)`` adds one child job per payload (same priority and
   creator as the parent) in the parent's transaction, and returns their ids.
2. Returning :data:`WAIT_FOR_CHILDREN` commits the children and puts the parent in status
   ``waiting`` (no lease, no worker).
3. When the last child succeeds, the parent goes back to ``queued`` and its function is called
   again, now with ``ctx.resumed`` true; ``ctx.children_results()`` returns the children's
   results in spawn order. A resume is not a new attempt.
4. When a child fails for good (retries exhausted) or is cancelled, the parent fails with
   ``error_type = "ChildFailed"`` and the child's message; its other unfinished children are
   cancelled. Cancelling the parent cancels its unfinished children.

One fan-out round per parent: ``spawn_children`` refuses to run on a resumed parent (chain
parents for multi-stage work).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Iterable, Mapping, Sequence
from datetime import UTC, datetime
from typing import Any

from sqlalchemy import func, select, update
from sqlalchemy.exc import IntegrityError, OperationalError
from sqlalchemy.orm import Session, sessionmaker

from app import access
from app.errors import Conflict, InvalidInput, NotFound
from app.models.base import utcnow
from app.models.jobs import ACTIVE_STATUSES, FINISHED_STATUSES, JOB_STATUSES, Job, WorkerHeartbeat
from app.models.users import User
from app.settings import Settings

__all__ = [
    "DEFAULT_MAX_ATTEMPTS",
    "JobCancelled",
    "JobReleased",
    "TaskContext",
    "WAIT_FOR_CHILDREN",
    "cancel_job",
    "cancel_tree",
    "enqueue_job",
    "get_job",
    "get_job_for_user",
    "list_jobs",
    "list_workers",
]

logger = logging.getLogger(__name__)

DEFAULT_MAX_ATTEMPTS = 3
PROGRESS_MIN_INTERVAL_S = 0.5
CANCEL_POLL_INTERVAL_S = 0.5
SIDE_WRITE_BUSY_TIMEOUT_MS = 250  # SQLite: progress writes give up rather than stall a task
MAX_ERROR_CHARS = 10_000
MAX_KIND_CHARS = 64
#: Priorities: a job a user waits for goes before background work.
PRIORITY_INTERACTIVE = 10
PRIORITY_DEFAULT = 0
PRIORITY_BACKGROUND = -10
WORKER_ALIVE_HEARTBEATS = 3  # a worker is alive if seen within this many heartbeat intervals

_JOBS = Job.__table__


class _WaitForChildren:
    """Sentinel type of :data:`WAIT_FOR_CHILDREN`."""

    _instance: _WaitForChildren | None = None

    def __new__(cls) -> _WaitForChildren:
        if cls._instance is None:
            cls._instance = super().__new__(cls)
        return cls._instance

    def __repr__(self) -> str:
        return "WAIT_FOR_CHILDREN"


#: Return this from a task after ``ctx.spawn_children(...)`` to wait for the children.
WAIT_FOR_CHILDREN = _WaitForChildren()


class JobCancelled(Exception):
    """Raised by :meth:`TaskContext.check_cancelled` when cancellation was requested."""


class JobReleased(Exception):
    """Raised by :meth:`TaskContext.check_cancelled` when this worker must give the job up.

    Either the worker is shutting down (the job is put back in the queue) or its lease was
    taken over by another worker (nothing is written).
    """


# --------------------------------------------------------------------------- queue use cases


def enqueue_job(
    session: Session,
    kind: str,
    payload: Mapping[str, Any] | None = None,
    *,
    priority: int = 0,
    idempotency_key: str | None = None,
    created_by_id: int | None = None,
    parent_id: int | None = None,
    max_attempts: int | None = None,
    scheduled_at: datetime | None = None,
    settings: Settings | None = None,
) -> Job:
    """Add a queued job (flushes, does not commit).

    Parameters
    ----------
    session : Session
        The caller's session; the caller commits (usually together with its own rows).
    kind : str
        Task name registered in :mod:`worker.tasks`, e.g. ``"transfers.run"``.
    payload : mapping
        JSON-serialisable arguments of the task.
    priority : int
        Higher runs first (a transfer a user waits for: 10; nightly retrain: 0).
    idempotency_key : str, optional
        When a job with this key exists it is returned instead of adding a new one.
    max_attempts : int, optional
        Attempts before ``failed``; defaults to ``settings.max_attempts`` or 3.
    scheduled_at : datetime, optional
        Not run before this time (UTC); defaults to now.

    Returns
    -------
    Job
        The new (or existing, for a repeated idempotency key) job, with its id assigned.
    """
    if not kind or len(kind) > MAX_KIND_CHARS:
        raise InvalidInput(f"job kind must be 1..{MAX_KIND_CHARS} characters, got {kind!r}")
    if max_attempts is None:
        max_attempts = settings.max_attempts if settings is not None else DEFAULT_MAX_ATTEMPTS
    if max_attempts < 1:
        raise InvalidInput(f"max_attempts must be >= 1, got {max_attempts}")
    if idempotency_key is not None:
        existing = session.scalar(select(Job).where(Job.idempotency_key == idempotency_key))
        if existing is not None:
            return existing
    job = Job(
        kind=kind,
        payload=dict(payload or {}),
        status="queued",
        priority=int(priority),
        progress=0.0,
        message="",
        attempts=0,
        max_attempts=int(max_attempts),
        scheduled_at=scheduled_at or utcnow(),
        cancel_requested=False,
        idempotency_key=idempotency_key,
        created_by_id=created_by_id,
        parent_id=parent_id,
    )
    if idempotency_key is None:
        session.add(job)
        session.flush()
        return job
    try:
        with session.begin_nested():
            session.add(job)
            session.flush()
    except IntegrityError:
        # another transaction inserted the same key concurrently and committed first
        existing = session.scalar(select(Job).where(Job.idempotency_key == idempotency_key))
        if existing is None:
            raise
        return existing
    return job


def find_job_result_row(session: Session, idempotency_key: str | None, row_type: type):
    """A retried request's earlier ``(row, job)``: the job holding ``idempotency_key`` and the
    ``row_type`` row (e.g. ``Transfer``, ``Evaluation``) whose ``job_id`` points at it.

    None when there is no key, no such job, or no such row.
    """
    if idempotency_key is None:
        return None
    job = session.scalar(select(Job).where(Job.idempotency_key == idempotency_key))
    if job is None:
        return None
    row = session.scalar(select(row_type).where(row_type.job_id == job.id))
    return None if row is None else (row, job)


def get_job(session: Session, job_id: int) -> Job:
    """Return job ``job_id`` or raise :class:`NotFound`."""
    job = session.get(Job, job_id)
    if job is None:
        raise NotFound(f"job {job_id} not found")
    return job


def get_job_for_user(session: Session, job_id: int, user: User) -> Job:
    """Job ``job_id`` if ``user`` may see it (:func:`app.access.can_read_job`: an admin every
    job, anyone else their own); else :class:`NotFound`, as if it did not exist."""
    job = get_job(session, job_id)
    if not access.can_read_job(user, job):
        raise NotFound(f"job {job_id} not found")
    return job


def list_jobs(
    session: Session,
    *,
    status: str | None = None,
    kind: str | None = None,
    created_by_id: int | None = None,
    parent_id: int | None = None,
    limit: int = 50,
    offset: int = 0,
    user: User | None = None,
) -> tuple[list[Job], int]:
    """Jobs newest first, filtered (to those ``user`` may see, :func:`app.access.job_filter`,
    when given), with the total count before paging."""
    if status is not None and status not in JOB_STATUSES:
        raise InvalidInput(f"status must be one of {', '.join(JOB_STATUSES)}, got {status!r}")
    if limit < 1 or offset < 0:
        raise InvalidInput(f"need limit >= 1 and offset >= 0, got limit={limit}, offset={offset}")
    conditions = []
    if status is not None:
        conditions.append(Job.status == status)
    if kind is not None:
        conditions.append(Job.kind == kind)
    if created_by_id is not None:
        conditions.append(Job.created_by_id == created_by_id)
    if parent_id is not None:
        conditions.append(Job.parent_id == parent_id)
    if user is not None:
        conditions.append(access.job_filter(user))
    total = session.scalar(select(func.count()).select_from(Job).where(*conditions)) or 0
    items = session.scalars(
        select(Job).where(*conditions).order_by(Job.id.desc()).limit(limit).offset(offset)
    ).all()
    return list(items), int(total)


def cancel_job(session: Session, job_id: int) -> Job:
    """Cancel a job and its unfinished children, and commit.

    A queued or waiting job becomes ``cancelled`` at once. A running job gets
    ``cancel_requested``; its worker stops it at the next ``ctx.check_cancelled()`` (or when it
    completes) and discards its result. Raises :class:`NotFound`, or :class:`Conflict` when the
    job has already finished.
    """
    now = utcnow()
    job = session.execute(
        select(Job).where(Job.id == job_id).with_for_update()
    ).scalar_one_or_none()
    if job is None:
        raise NotFound(f"job {job_id} not found")
    if job.status in FINISHED_STATUSES:
        raise Conflict(f"job {job_id} has already finished ({job.status})")
    cancel_tree(session, [job_id], now, reason=f"cancelled (job {job_id})")
    session.commit()
    session.refresh(job)
    return job


def list_workers(
    session: Session,
    settings: Settings,
    *,
    now: datetime | None = None,
    include_stopped: bool = True,
    limit: int = 100,
    offset: int = 0,
) -> tuple[list[dict[str, Any]], int]:
    """Worker heartbeats, most recently seen first, each with ``alive``.

    A worker is alive when its state is not ``stopped`` and it was seen within
    ``WORKER_ALIVE_HEARTBEATS`` heartbeat intervals.
    """
    now = now or utcnow()
    window_s = WORKER_ALIVE_HEARTBEATS * settings.heartbeat_interval_s
    conditions = [] if include_stopped else [WorkerHeartbeat.state != "stopped"]
    total = (
        session.scalar(select(func.count()).select_from(WorkerHeartbeat).where(*conditions)) or 0
    )
    rows = session.scalars(
        select(WorkerHeartbeat)
        .where(*conditions)
        .order_by(WorkerHeartbeat.last_seen_at.desc(), WorkerHeartbeat.worker_id)
        .limit(limit)
        .offset(offset)
    ).all()
    items = []
    for hb in rows:
        seen = hb.last_seen_at if hb.last_seen_at.tzinfo else hb.last_seen_at.replace(tzinfo=UTC)
        items.append(
            {
                "worker_id": hb.worker_id,
                "hostname": hb.hostname,
                "pid": hb.pid,
                "state": hb.state,
                "current_job_id": hb.current_job_id,
                "last_seen_at": seen,
                "alive": hb.state != "stopped" and (now - seen).total_seconds() <= window_s,
            }
        )
    return items, int(total)


def cancel_tree(session: Session, job_ids: Sequence[int], now: datetime, *, reason: str) -> None:
    """Cancel ``job_ids`` and, breadth first, all their unfinished descendants (no commit)."""
    level = list(job_ids)
    while level:
        session.execute(
            update(_JOBS)
            .where(_JOBS.c.id.in_(level), _JOBS.c.status.in_(("queued", "waiting")))
            .values(
                status="cancelled",
                finished_at=now,
                cancel_requested=True,
                lease_expires_at=None,
                message=reason,
            )
        )
        session.execute(
            update(_JOBS)
            .where(_JOBS.c.id.in_(level), _JOBS.c.status == "running")
            .values(cancel_requested=True, message="cancellation requested")
        )
        level = list(
            session.scalars(
                select(_JOBS.c.id).where(
                    _JOBS.c.parent_id.in_(level), _JOBS.c.status.in_(ACTIVE_STATUSES)
                )
            )
        )


# --------------------------------------------------------------------------- task context


class TaskContext:
    """What a task function receives besides its payload.

    Attributes
    ----------
    session : Session
        A fresh session for this job; the worker commits it with the job's completion.
    settings : Settings
        The worker's settings.
    job_id : int
    kind : str
        The task name.
    payload : dict
    attempt : int
        1-based attempt number.
    worker_id : str
    """

    def __init__(
        self,
        *,
        session: Session,
        settings: Settings,
        job_id: int,
        kind: str,
        payload: dict[str, Any],
        session_factory: sessionmaker[Session],
        worker_id: str,
        attempt: int,
        priority: int = 0,
        created_by_id: int | None = None,
        stop_event: threading.Event | None = None,
        clock: Any = time.monotonic,
    ) -> None:
        self.session = session
        self.settings = settings
        self.job_id = job_id
        self.kind = kind
        self.payload = payload
        self.worker_id = worker_id
        self.attempt = attempt
        self.priority = priority
        self.created_by_id = created_by_id
        self._factory = session_factory
        self._stop_event = stop_event
        self._clock = clock
        self._last_progress_at: float | None = None
        self._last_cancel_check_at: float | None = None
        self._cancel_requested = False
        self._lost = False
        self._spawned: list[int] = []
        self._resumed: bool | None = None
        self.last_progress: tuple[float, str] = (0.0, "")

    # -- flags set by the worker's heartbeat -------------------------------------------------

    def mark_cancel_requested(self) -> None:
        self._cancel_requested = True

    def mark_lost(self) -> None:
        """The lease was taken over (or the job row changed hands); stop as soon as possible."""
        self._lost = True

    @property
    def lost(self) -> bool:
        return self._lost

    # -- progress ----------------------------------------------------------------------------

    def progress(self, fraction: float, message: str = "", *, force: bool = False) -> bool:
        """Record progress ``fraction`` (0..1) and a short ``message``; returns True if written.

        Writes happen in their own short transaction (visible to the API at once), at most
        every ``PROGRESS_MIN_INTERVAL_S`` seconds unless ``force`` or ``fraction >= 1``.
        """
        value = float(fraction)
        if not math.isfinite(value):
            raise InvalidInput(f"progress fraction must be finite, got {fraction!r}")
        value = min(max(value, 0.0), 1.0)
        self.last_progress = (value, message)
        now = self._clock()
        due = (
            force
            or value >= 1.0
            or self._last_progress_at is None
            or now - self._last_progress_at >= PROGRESS_MIN_INTERVAL_S
        )
        if not due:
            return False
        self._last_progress_at = now
        written = self._side_update(progress=value, message=message[:2000])
        return written

    # -- cancellation ------------------------------------------------------------------------

    def check_cancelled(self) -> None:
        """Raise :class:`JobCancelled` / :class:`JobReleased` if the job must stop now."""
        if self._stop_event is not None and self._stop_event.is_set():
            raise JobReleased(f"job {self.job_id}: worker {self.worker_id} is shutting down")
        now = self._clock()
        if (
            not self._cancel_requested
            and not self._lost
            and (
                self._last_cancel_check_at is None
                or now - self._last_cancel_check_at >= CANCEL_POLL_INTERVAL_S
            )
        ):
            self._last_cancel_check_at = now
            self._refresh_flags()
        if self._lost:
            raise JobReleased(f"job {self.job_id}: worker {self.worker_id} lost its lease")
        if self._cancel_requested:
            raise JobCancelled(f"job {self.job_id} was cancelled")

    def _refresh_flags(self) -> None:
        with self._factory() as side:
            row = side.execute(
                select(
                    _JOBS.c.status, _JOBS.c.worker_id, _JOBS.c.attempts, _JOBS.c.cancel_requested
                ).where(_JOBS.c.id == self.job_id)
            ).first()
        if row is None:
            self._lost = True
            return
        if row.cancel_requested:
            self._cancel_requested = True
        if (
            row.status != "running"
            or row.worker_id != self.worker_id
            or row.attempts != (self.attempt)
        ):
            self._lost = True

    def _task_holds_sqlite_write_lock(self) -> bool:
        """SQLite allows one writer: while the task's own transaction has written, another
        connection's write could only wait for it, so progress is not written then."""
        if not self.session.in_transaction():
            return False
        conn = self.session.connection()
        if conn.dialect.name != "sqlite":
            return False
        return bool(getattr(conn.connection.dbapi_connection, "in_transaction", False))

    def _side_update(self, **values: Any) -> bool:
        """Update this job's row in a separate short transaction, guarded by ownership."""
        if self._task_holds_sqlite_write_lock():
            return False
        try:
            with self._factory() as side:
                conn = side.connection()
                sqlite = conn.dialect.name == "sqlite"
                if sqlite:
                    conn.exec_driver_sql(f"PRAGMA busy_timeout={SIDE_WRITE_BUSY_TIMEOUT_MS}")
                try:
                    row = conn.execute(
                        update(_JOBS)
                        .where(
                            _JOBS.c.id == self.job_id,
                            _JOBS.c.status == "running",
                            _JOBS.c.worker_id == self.worker_id,
                            _JOBS.c.attempts == self.attempt,
                        )
                        .values(**values)
                        .returning(_JOBS.c.cancel_requested)
                    ).first()
                finally:
                    if sqlite:
                        conn.exec_driver_sql("PRAGMA busy_timeout=30000")
                side.commit()
        except OperationalError as exc:  # SQLite busy: the task holds the write lock
            logger.debug(
                "progress not written: %s",
                exc.orig,
                extra={"job_id": self.job_id, "task": self.kind},
            )
            return False
        if row is None:
            self._lost = True
            return False
        if row.cancel_requested:
            self._cancel_requested = True
        return True

    # -- parent / children -------------------------------------------------------------------

    @property
    def resumed(self) -> bool:
        """True when this call follows the completion of children spawned earlier."""
        if self._resumed is None:
            n = self.session.scalar(
                select(func.count()).select_from(_JOBS).where(_JOBS.c.parent_id == self.job_id)
            )
            self._resumed = bool(n) and not self._spawned
        return self._resumed

    def spawn_children(
        self,
        kind: str,
        payloads: Iterable[Mapping[str, Any]],
        *,
        priority: int | None = None,
        max_attempts: int | None = None,
    ) -> list[int]:
        """Add one child job per payload (committed with the parent); return their ids.

        Return :data:`WAIT_FOR_CHILDREN` afterwards. See the module docstring.
        """
        if self.resumed:
            raise InvalidInput(
                f"job {self.job_id} already has children; one fan-out round per parent"
            )
        items = [dict(p) for p in payloads]
        if not items:
            raise InvalidInput(f"job {self.job_id}: spawn_children needs at least one payload")
        ids: list[int] = []
        for item in items:
            child = enqueue_job(
                self.session,
                kind,
                item,
                priority=self.priority if priority is None else priority,
                created_by_id=self.created_by_id,
                parent_id=self.job_id,
                max_attempts=max_attempts,
                settings=self.settings,
            )
            ids.append(child.id)
        self._spawned.extend(ids)
        self._resumed = False
        return ids

    @property
    def spawned(self) -> list[int]:
        """Ids of children spawned during this call."""
        return list(self._spawned)

    def children_results(self) -> list[dict[str, Any]]:
        """Results of this job's children in spawn order (all must have succeeded)."""
        rows = self.session.execute(
            select(_JOBS.c.id, _JOBS.c.status, _JOBS.c.result)
            .where(_JOBS.c.parent_id == self.job_id)
            .order_by(_JOBS.c.id)
        ).all()
        unfinished = [r.id for r in rows if r.status != "succeeded"]
        if unfinished:
            raise Conflict(f"job {self.job_id}: children {unfinished[:10]} have not succeeded yet")
        return [dict(r.result or {}) for r in rows]
