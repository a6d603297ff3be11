"""The job queue: every statement on the ``jobs`` table, behind one lease-ownership guard.

Services enqueue, read and cancel jobs here; the worker (:mod:`worker`) claims, heartbeats,
reports progress, completes, fails, releases and sweeps them here; the scheduler prunes them
here. No other module issues SQL on ``jobs``.

The guard
---------
A claim sets ``status = 'running'``, the claiming ``worker_id`` and ``attempts + 1``. That
triple is the job's :class:`~app.services.job_types.Lease`; every later write of the running
job (heartbeat, progress, completion, failure, release, cancellation while running) is an
``UPDATE ... WHERE`` :func:`_owned` ``(lease)``, so a worker that lost its lease (swept,
re-claimed by another) matches no row and writes nothing. Row locks are taken parent first,
then child.

Wake-ups
--------
:func:`enqueue_job` (and every re-queue that is due now) sends ``NOTIFY motionstyle_jobs`` on
PostgreSQL inside the enqueuing transaction, so idle workers listening on the channel wake
when it commits (and not at all when it rolls back). On every database it also marks the
session, so :func:`on_jobs_committed` can wake a worker thread in the same process.

Tasks see :class:`app.services.job_types.TaskContext` (a protocol; the worker's
implementation is :class:`worker.context.JobContext`) and receive their payload validated
against :data:`app.schemas.tasks.TASK_PAYLOADS`. The values passed around these statements
(the claimed job, its :class:`~app.services.job_types.Lease`, the answer of a guarded write,
the job logger) are in :mod:`app.services.job_types`, which issues no SQL.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from datetime import datetime, timedelta
from typing import Any, NamedTuple

from sqlalchemy import ColumnElement, delete, event, exists, func, select, text, update
from sqlalchemy.exc import IntegrityError, OperationalError, SQLAlchemyError
from sqlalchemy.orm import Session, aliased, sessionmaker

from app import access
from app.errors import Conflict, InvalidInput, NotFound
from app.schemas.tasks import TaskPayload, parse_payload, payload_json
from app.services.job_types import (
    WAIT_FOR_CHILDREN,
    ClaimedJob,
    Lease,
    LeaseCheck,
    job_logger,
    logger,
)
from app.settings import Settings
from app.tables.base import Base, utcnow
from app.tables.jobs import ACTIVE_STATUSES, FINISHED_STATUSES, JOB_STATUSES, Job
from app.tables.users import User

__all__ = [
    "NOTIFY_CHANNEL",
    "cancel_job",
    "claim_next",
    "complete_job",
    "enqueue_job",
    "fail_job",
    "get_job",
    "get_job_for_user",
    "JOB_COUNT_LIMIT",
    "JobPage",
    "list_jobs",
    "list_jobs_for_user",
    "on_jobs_committed",
    "prune_finished_jobs",
    "release_job",
    "report_progress",
    "scoped_key",
    "status_from_job",
    "sweep_expired_leases",
]

DEFAULT_MAX_ATTEMPTS = 3
MAX_ERROR_CHARS = 10_000
MAX_KIND_CHARS = 64
MAX_MESSAGE_CHARS = 2000
SIDE_WRITE_BUSY_TIMEOUT_MS = 250  # SQLite: progress writes give up rather than stall a task
DEFAULT_BUSY_TIMEOUT_MS = 30_000
NOTIFY_CHANNEL = "motionstyle_jobs"
_ENQUEUED = "motionstyle.jobs_enqueued"  # Session.info flag: this transaction queued work
#: Priorities: a job a user waits for goes before background work.
PRIORITY_INTERACTIVE = 10
PRIORITY_DEFAULT = 0
PRIORITY_BACKGROUND = -10

JOBS = Job.__table__


# --------------------------------------------------------------------------- the guard


def _owned(lease: Lease) -> list[Any]:
    """The one ownership guard: the row is still this lease's running attempt."""
    return [
        JOBS.c.id == lease.job_id,
        JOBS.c.status == "running",
        JOBS.c.worker_id == lease.worker_id,
        JOBS.c.attempts == lease.attempt,
    ]


# --------------------------------------------------------------------------- enqueue


def _notify(session: Session) -> None:
    """Wake idle workers when this transaction commits (see the module notes)."""
    session.info[_ENQUEUED] = True
    if session.get_bind().dialect.name == "postgresql":
        session.execute(text("SELECT pg_notify(:channel, '')"), {"channel": NOTIFY_CHANNEL})


def on_jobs_committed(
    session_factory: sessionmaker[Session], callback: Callable[[], None]
) -> Callable[[], None]:
    """Call ``callback`` after every commit of a ``session_factory`` session that queued a job
    (an in-process worker's wake-up). Returns a function that removes the hook."""

    def _committed(session: Session) -> None:
        if session.info.pop(_ENQUEUED, False):
            callback()

    def _rolled_back(session: Session) -> None:
        session.info.pop(_ENQUEUED, None)

    event.listen(session_factory, "after_commit", _committed)
    event.listen(session_factory, "after_rollback", _rolled_back)

    def remove() -> None:
        event.remove(session_factory, "after_commit", _committed)
        event.remove(session_factory, "after_rollback", _rolled_back)

    return remove


def scoped_key(kind: str, user_id: int | None, key: str | None) -> str | None:
    """The job idempotency key for a request's ``Idempotency-Key``: unique per task kind and
    user, so two users (or two tasks) sending the same header value never share a job.

    >>> scoped_key("transfers.run", 7, "abc"), scoped_key("transfers.run", 7, None)
    ('transfers.run:7:abc', None)
    """
    return None if key is None else f"{kind}:{user_id}:{key}"


def enqueue_job(
    session: Session,
    kind: str,
    payload: TaskPayload | Mapping[str, Any] | None = None,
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
    payload : TaskPayload or mapping
        The task's arguments, checked against its model in
        :data:`app.schemas.tasks.TASK_PAYLOADS` (:class:`InvalidInput` when they do not fit).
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
    data = payload_json(parse_payload(kind, payload))
    if max_attempts is None:
        max_attempts = settings.max_attempts if settings is not None else DEFAULT_MAX_ATTEMPTS
    if max_attempts < 1:
        raise InvalidInput(f"max_attempts must be >= 1, got {max_attempts}")
    if idempotency_key is not None:
        existing = session.scalar(select(Job).where(Job.idempotency_key == idempotency_key))
        if existing is not None:
            return existing
    now = utcnow()
    job = Job(
        kind=kind,
        payload=data,
        status="queued",
        priority=int(priority),
        progress=0.0,
        message="",
        attempts=0,
        max_attempts=int(max_attempts),
        scheduled_at=scheduled_at or now,
        cancel_requested=False,
        idempotency_key=idempotency_key,
        created_by_id=created_by_id,
        parent_id=parent_id,
    )
    if idempotency_key is None:
        session.add(job)
        session.flush()
    else:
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
    if job.scheduled_at <= now:
        _notify(session)
    return job


# --------------------------------------------------------------------------- reads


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
    job = session.get(Job, job_id)
    access.require(job is not None and access.can_read_job(user, job), f"job {job_id} not found")
    return job


# a job list counts this many matching jobs at most
JOB_COUNT_LIMIT = 10_000


class JobPage(NamedTuple):
    """One page of jobs; ``total`` is exact when ``total_exact``, else "more than
    :data:`JOB_COUNT_LIMIT`" and equal to it."""

    items: list[Job]
    total: int
    total_exact: bool


def list_jobs(
    session: Session,
    *,
    status: str | None = None,
    kind: str | None = None,
    created_by_id: int | None = None,
    parent_id: int | None = None,
    limit: int = 50,
    offset: int = 0,
    visible_to: ColumnElement[bool] | None = None,
) -> JobPage:
    """Jobs newest first, filtered, with the count before paging. No access check (the
    worker, the CLI): a request lists through :func:`list_jobs_for_user`.

    The count stops at :data:`JOB_COUNT_LIMIT` (``total_exact`` False beyond it): the jobs
    page asks every two seconds, and counting a million finished jobs took 65 ms
    (``bench/bench_job_soak.py``), where the page itself is an index walk of 50 rows.
    """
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
    if visible_to is not None:
        conditions.append(visible_to)
    counted = select(Job.id).where(*conditions).limit(JOB_COUNT_LIMIT + 1).subquery()
    total = int(session.scalar(select(func.count()).select_from(counted)) or 0)
    items = session.scalars(
        select(Job).where(*conditions).order_by(Job.id.desc()).limit(limit).offset(offset)
    ).all()
    return JobPage(list(items), min(total, JOB_COUNT_LIMIT), total <= JOB_COUNT_LIMIT)


def list_jobs_for_user(session: Session, user: User, **filters: Any) -> JobPage:
    """:func:`list_jobs` of the jobs ``user`` may see (:func:`app.access.job_filter`: an admin
    every job, anyone else their own)."""
    return list_jobs(session, visible_to=access.job_filter(user), **filters)


def status_from_job(session: Session, row_status: str, job_id: int | None) -> str:
    """The status of a row a job produces (a transfer, an evaluation), derived from its job.

    A finished row keeps its own status; otherwise a failed or cancelled job shows as such,
    a running or waiting job (parent of child jobs) as ``running``, a queued one as the row.
    """
    if row_status in FINISHED_STATUSES or job_id is None:
        return row_status
    job_status = session.scalar(select(JOBS.c.status).where(JOBS.c.id == job_id))
    if job_status in ("failed", "cancelled"):
        return job_status
    if job_status in ("running", "waiting"):
        return "running"
    return row_status


def job_started_at(session: Session, job_id: int) -> datetime | None:
    """When job ``job_id``'s latest attempt started (None when it never ran or is gone)."""
    return session.scalar(select(JOBS.c.started_at).where(JOBS.c.id == job_id))


def job_with_key_exists(session: Session, idempotency_key: str) -> bool:
    return session.scalar(
        select(JOBS.c.id).where(JOBS.c.idempotency_key == idempotency_key)
    ) is not None


def active_job_exists(session: Session, kind: str) -> bool:
    """Whether a job of ``kind`` is queued, running or waiting."""
    return session.scalar(
        select(JOBS.c.id).where(JOBS.c.kind == kind, JOBS.c.status.in_(ACTIVE_STATUSES)).limit(1)
    ) is not None


def count_jobs(session: Session, kind: str) -> int:
    """How many jobs of ``kind`` exist (any status)."""
    return int(
        session.scalar(select(func.count()).select_from(JOBS).where(JOBS.c.kind == kind)) or 0
    )


def count_children(session: Session, job_id: int) -> int:
    return int(
        session.scalar(
            select(func.count()).select_from(JOBS).where(JOBS.c.parent_id == job_id)
        ) or 0
    )


def children_results(session: Session, job_id: int) -> list[dict[str, Any]]:
    """Results of job ``job_id``'s children in spawn order (all must have succeeded)."""
    rows = session.execute(
        select(JOBS.c.id, JOBS.c.status, JOBS.c.result)
        .where(JOBS.c.parent_id == job_id)
        .order_by(JOBS.c.id)
    ).all()
    unfinished = [r.id for r in rows if r.status != "succeeded"]
    if unfinished:
        raise Conflict(f"job {job_id}: children {unfinished[:10]} have not succeeded yet")
    return [dict(r.result or {}) for r in rows]


# --------------------------------------------------------------------------- cancel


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
    _cancel_tree(session, [job_id], now, reason=f"cancelled (job {job_id})")
    session.commit()
    session.refresh(job)
    return job


def _cancel_tree(session: Session, job_ids: Sequence[int], now: datetime, *, reason: str) -> None:
    """Cancel ``job_ids`` and, breadth first, all their unfinished descendants (no commit)."""
    level = list(job_ids)
    while level:
        session.execute(
            update(JOBS)
            .where(JOBS.c.id.in_(level), JOBS.c.status.in_(("queued", "waiting")))
            .values(
                status="cancelled",
                finished_at=now,
                cancel_requested=True,
                lease_expires_at=None,
                message=reason,
            )
        )
        session.execute(
            update(JOBS)
            .where(JOBS.c.id.in_(level), JOBS.c.status == "running")
            .values(cancel_requested=True, message="cancellation requested")
        )
        level = list(
            session.scalars(
                select(JOBS.c.id).where(
                    JOBS.c.parent_id.in_(level), JOBS.c.status.in_(ACTIVE_STATUSES)
                )
            )
        )


def _lock(session: Session, job_id: int) -> None:
    """Row-lock job ``job_id`` (PostgreSQL; SQLite already has one writer). Parents first."""
    session.execute(select(JOBS.c.id).where(JOBS.c.id == job_id).with_for_update())


# --------------------------------------------------------------------------- claim and lease


def claim_next(
    session: Session, worker_id: str, lease_s: float, *, now: datetime | None = None
) -> ClaimedJob | None:
    """Claim the most urgent runnable job for ``worker_id`` and commit; None when none is due.

    One ``UPDATE ... WHERE id = (SELECT id ... ORDER BY priority DESC, scheduled_at, id
    LIMIT 1) AND status = 'queued' RETURNING ...``; on PostgreSQL the sub-select carries
    ``FOR UPDATE SKIP LOCKED``, on SQLite the statement itself is the single-writer claim.
    """
    now = now or utcnow()
    pick = (
        select(JOBS.c.id)
        .where(JOBS.c.status == "queued", JOBS.c.scheduled_at <= now)
        .order_by(JOBS.c.priority.desc(), JOBS.c.scheduled_at, JOBS.c.id)
        .limit(1)
    )
    if session.get_bind().dialect.name == "postgresql":
        pick = pick.with_for_update(skip_locked=True)
    stmt = (
        update(JOBS)
        .where(JOBS.c.id == pick.scalar_subquery(), JOBS.c.status == "queued")
        .values(
            status="running",
            worker_id=worker_id,
            attempts=JOBS.c.attempts + 1,
            started_at=now,
            lease_expires_at=now + timedelta(seconds=lease_s),
        )
        .returning(
            JOBS.c.id,
            JOBS.c.kind,
            JOBS.c.payload,
            JOBS.c.attempts,
            JOBS.c.max_attempts,
            JOBS.c.priority,
            JOBS.c.parent_id,
            JOBS.c.created_by_id,
        )
    )
    try:
        row = session.execute(stmt).first()
        session.commit()
    except BaseException:
        session.rollback()
        raise
    if row is None:
        return None
    return ClaimedJob(
        id=row.id,
        kind=row.kind,
        payload=dict(row.payload or {}),
        attempts=row.attempts,
        max_attempts=row.max_attempts,
        priority=row.priority,
        parent_id=row.parent_id,
        created_by_id=row.created_by_id,
        worker_id=worker_id,
    )


def extend_lease(conn: Any, lease: Lease, lease_s: float, now: datetime) -> LeaseCheck:
    """Heartbeat: push the lease ``lease_s`` past ``now`` on connection ``conn`` (caller
    commits)."""
    row = conn.execute(
        update(JOBS)
        .where(*_owned(lease))
        .values(lease_expires_at=now + timedelta(seconds=lease_s))
        .returning(JOBS.c.cancel_requested)
    ).first()
    if row is None:
        return LeaseCheck(written=False, lost=True, cancel_requested=False)
    return LeaseCheck(written=True, lost=False, cancel_requested=bool(row.cancel_requested))


def check_lease(session_factory: sessionmaker[Session], lease: Lease) -> LeaseCheck:
    """Read whether ``lease`` still holds its job and whether cancellation was requested."""
    with session_factory() as side:
        row = side.execute(select(JOBS.c.cancel_requested).where(*_owned(lease))).first()
    if row is None:
        return LeaseCheck(written=False, lost=True, cancel_requested=False)
    return LeaseCheck(written=False, lost=False, cancel_requested=bool(row.cancel_requested))


def report_progress(
    session_factory: sessionmaker[Session], lease: Lease, fraction: float, message: str
) -> LeaseCheck:
    """Write progress in its own short transaction (visible to the API at once).

    On SQLite a busy database (the task's own transaction holds the write lock) gives up
    after ``SIDE_WRITE_BUSY_TIMEOUT_MS`` and reports not written.
    """
    try:
        with session_factory() as side:
            conn = side.connection()
            sqlite = conn.dialect.name == "sqlite"
            if sqlite:
                conn.exec_driver_sql(f"PRAGMA busy_timeout={SIDE_WRITE_BUSY_TIMEOUT_MS}")
            try:
                row = conn.execute(
                    update(JOBS)
                    .where(*_owned(lease))
                    .values(progress=fraction, message=message[:MAX_MESSAGE_CHARS])
                    .returning(JOBS.c.cancel_requested)
                ).first()
            finally:
                if sqlite:
                    conn.exec_driver_sql(f"PRAGMA busy_timeout={DEFAULT_BUSY_TIMEOUT_MS}")
            side.commit()
    except OperationalError as exc:  # SQLite busy: the task holds the write lock
        logger.debug("progress of job %s not written: %s", lease.job_id, exc.orig)
        return LeaseCheck(written=False, lost=False, cancel_requested=False)
    if row is None:
        return LeaseCheck(written=False, lost=True, cancel_requested=False)
    return LeaseCheck(written=True, lost=False, cancel_requested=bool(row.cancel_requested))


# --------------------------------------------------------------------------- finishing


def complete_job(
    session: Session,
    job: ClaimedJob,
    result: Any,
    *,
    spawned: int = 0,
    message: str = "",
    before_commit: Callable[[Any, datetime], None] | None = None,
) -> str:
    """Commit the task's writes (in ``session``) with the job's completion; returns the new
    status: ``succeeded``, ``waiting`` (for ``spawned`` children), ``cancelled`` or ``lost``.

    ``before_commit(connection, now)`` runs in the same transaction (the worker's own row).
    Raises TypeError for a result that is not a dict (or ``WAIT_FOR_CHILDREN`` without
    children); the caller records that as the job's failure.
    """
    now = utcnow()
    if result is WAIT_FOR_CHILDREN:
        if not spawned:
            raise TypeError(
                f"task {job.kind} returned WAIT_FOR_CHILDREN without spawning children"
            )
        values: dict[str, Any] = dict(
            status="waiting",
            lease_expires_at=None,
            worker_id=None,
            message=f"waiting for {spawned} child jobs",
        )
    else:
        if result is None:
            result = {}
        if not isinstance(result, dict):
            raise TypeError(f"task {job.kind} returned {type(result).__name__}, expected a dict")
        values = dict(
            status="succeeded",
            result=result,
            progress=1.0,
            finished_at=now,
            lease_expires_at=None,
            error_type=None,
            error=None,
            message=message or "done",
        )
    if job.parent_id is not None:
        _lock(session, job.parent_id)
    res = session.execute(
        update(JOBS)
        .where(*_owned(job.lease), JOBS.c.cancel_requested.is_(False))
        .values(**values)
    )
    if res.rowcount != 1:
        session.rollback()
        row = session.execute(
            select(JOBS.c.cancel_requested).where(*_owned(job.lease))
        ).first()
        session.rollback()
        if row is not None and row.cancel_requested:
            return finish_cancelled(session, job)
        job_logger(job.id, job.kind).warning("lease lost before completion; result discarded")
        return "lost"
    if values["status"] == "succeeded" and job.parent_id is not None:
        _settle_parent(session, job.parent_id, now)
    if before_commit is not None:
        before_commit(session.connection(), now)
    session.commit()
    return values["status"]


def finish_cancelled(session: Session, job: ClaimedJob) -> str:
    """A running job whose cancellation was requested: ``cancelled``, result discarded, its
    unfinished children cancelled, its parent settled; commits. ``lost`` without the lease."""
    now = utcnow()
    if job.parent_id is not None:
        _lock(session, job.parent_id)
    res = session.execute(
        update(JOBS)
        .where(*_owned(job.lease))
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
    kids = list(
        session.scalars(
            select(JOBS.c.id).where(
                JOBS.c.parent_id == job.id, JOBS.c.status.in_(ACTIVE_STATUSES)
            )
        )
    )
    if kids:
        _cancel_tree(session, kids, now, reason=f"cancelled: parent {job.id} cancelled")
    if job.parent_id is not None:
        _settle_parent(session, job.parent_id, now)
    session.commit()
    return "cancelled"


def release_job(session: Session, job: ClaimedJob, reason: str) -> str:
    """Give a running job back to the queue (not a failed attempt); commits. ``queued`` or
    ``lost``."""
    res = session.execute(
        update(JOBS)
        .where(*_owned(job.lease))
        .values(
            status="queued",
            worker_id=None,
            lease_expires_at=None,
            attempts=JOBS.c.attempts - 1,
            scheduled_at=utcnow(),
            message=reason[:MAX_MESSAGE_CHARS],
        )
    )
    if res.rowcount == 1:
        _notify(session)
    session.commit()
    return "queued" if res.rowcount == 1 else "lost"


def fail_job(
    session: Session, job: ClaimedJob, exc: BaseException, retry_at: datetime | None
) -> str:
    """Record a failed attempt: re-queued at ``retry_at``, or ``failed`` for good when it is
    None (the parent is then settled); commits. Returns ``queued``, ``failed`` or ``lost``."""
    now = utcnow()
    error_type = type(exc).__name__
    error = (str(exc) or repr(exc))[:MAX_ERROR_CHARS]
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
            _lock(session, job.parent_id)
    res = session.execute(update(JOBS).where(*_owned(job.lease)).values(**values))
    if res.rowcount != 1:
        session.rollback()
        job_logger(job.id, job.kind).warning(
            "failure not recorded: lease lost (%s: %s)", error_type, error
        )
        return "lost"
    if retry_at is None and job.parent_id is not None:
        _settle_parent(session, job.parent_id, now)
    if retry_at is not None and retry_at <= now:
        _notify(session)
    session.commit()
    return "queued" if retry_at is not None else "failed"


def _settle_parent(session: Session, parent_id: int, now: datetime) -> None:
    """After a child finished: resume, fail or keep waiting its parent (caller commits).

    The caller has locked the parent row before changing the child, so concurrent children
    finishing see each other's updates.
    """
    parent = session.execute(
        select(JOBS.c.id, JOBS.c.status, JOBS.c.kind).where(JOBS.c.id == parent_id)
    ).first()
    if parent is None or parent.status != "waiting":
        return
    counts = dict(
        session.execute(
            select(JOBS.c.status, func.count())
            .where(JOBS.c.parent_id == parent_id)
            .group_by(JOBS.c.status)
        ).all()
    )
    bad_child = (
        select(JOBS.c.id, JOBS.c.kind, JOBS.c.status, JOBS.c.error_type, JOBS.c.error)
        .order_by(JOBS.c.id)
        .limit(1)
    )
    if any(counts.get(s, 0) for s in ACTIVE_STATUSES):
        # a failed or cancelled child fails the parent at once
        bad = session.execute(
            bad_child.where(
                JOBS.c.parent_id == parent_id, JOBS.c.status.in_(("failed", "cancelled"))
            )
        ).first()
        if bad is None:
            return
    else:
        bad = session.execute(
            bad_child.where(JOBS.c.parent_id == parent_id, JOBS.c.status != "succeeded")
        ).first()
    log = job_logger(parent.id, parent.kind)
    if bad is None:
        session.execute(
            update(JOBS)
            .where(JOBS.c.id == parent_id, JOBS.c.status == "waiting")
            .values(
                status="queued",
                scheduled_at=now,
                # the resumed call is the same attempt, not a new one
                attempts=JOBS.c.attempts - 1,
                message="children done; resuming",
            )
        )
        _notify(session)
        log.info("all %d children succeeded; parent re-queued", counts.get("succeeded", 0))
        return
    if bad.status == "cancelled":
        detail = f"child job {bad.id} ({bad.kind}) was cancelled"
    else:
        detail = f"child job {bad.id} ({bad.kind}) failed: {bad.error_type}: {bad.error}"
    session.execute(
        update(JOBS)
        .where(JOBS.c.id == parent_id, JOBS.c.status == "waiting")
        .values(
            status="failed",
            finished_at=now,
            error_type="ChildFailed",
            error=detail[:MAX_ERROR_CHARS],
            message="failed: a child job failed",
        )
    )
    siblings = list(
        session.scalars(
            select(JOBS.c.id).where(
                JOBS.c.parent_id == parent_id, JOBS.c.status.in_(ACTIVE_STATUSES)
            )
        )
    )
    if siblings:
        _cancel_tree(session, siblings, now, reason=f"cancelled: parent {parent_id} failed")
    log.warning("parent failed: %s", detail)


def sweep_expired_leases(
    session_factory: sessionmaker[Session], *, now: datetime | None = None
) -> int:
    """Re-queue (or fail, when attempts are used up) running jobs whose lease has expired.

    Returns the number of jobs changed. Safe to run from every worker at once: each change is
    guarded by the expired lease, so only one of them wins.
    """
    now = now or utcnow()
    with session_factory() as session:
        expired = session.execute(
            select(
                JOBS.c.id,
                JOBS.c.kind,
                JOBS.c.attempts,
                JOBS.c.max_attempts,
                JOBS.c.cancel_requested,
                JOBS.c.parent_id,
                JOBS.c.worker_id,
            ).where(JOBS.c.status == "running", JOBS.c.lease_expires_at < now)
        ).all()
    changed = 0
    for job in expired:
        log = job_logger(job.id, job.kind)
        lease = Lease(job.id, job.worker_id, job.attempts)
        lost = f"worker {job.worker_id} lost its lease on attempt {job.attempts}"
        if job.cancel_requested:
            values: dict[str, Any] = dict(status="cancelled", message="cancelled")
        elif job.attempts >= job.max_attempts:
            values = dict(
                status="failed",
                error_type="LeaseExpired",
                error=f"{lost} (attempts used up: {job.attempts}/{job.max_attempts})",
                message="failed: lease expired",
            )
        else:
            values = dict(status="queued", scheduled_at=now, message=f"re-queued: {lost}")
        final = values["status"] != "queued"
        if final:
            values["finished_at"] = now
        with session_factory() as session:
            try:
                if job.parent_id is not None:
                    _lock(session, job.parent_id)
                res = session.execute(
                    update(JOBS)
                    .where(*_owned(lease), JOBS.c.lease_expires_at < now)
                    .values(worker_id=None, lease_expires_at=None, **values)
                )
                if res.rowcount != 1:
                    session.rollback()
                    continue
                if final and job.parent_id is not None:
                    _settle_parent(session, job.parent_id, now)
                if not final:
                    _notify(session)
                session.commit()
                changed += 1
                log.warning("lease expired (%s): %s", lost, values["status"])
            except SQLAlchemyError:
                session.rollback()
                log.exception("sweep failed for this job; will try again")
    return changed


# --------------------------------------------------------------------------- pruning


#: Columns that point at a job without keeping its result: pruning clears them instead of
#: keeping the job (a blend remembers which job made it, but is complete without it).
PROVENANCE_COLUMNS = frozenset({("blends", "created_by_job_id")})
#: Rows that are a job's input: pruned with the job.
INPUT_COLUMNS = frozenset({("job_uploads", "job_id")})


def _job_references() -> tuple[list[Any], list[Any], list[Any]]:
    """(columns that keep a job alive, provenance columns, input columns) of every foreign
    key to jobs.id."""
    keep, provenance, inputs = [], [], []
    for table in Base.metadata.tables.values():
        if table is JOBS:
            continue
        for fk in table.foreign_keys:
            if fk.column.table is JOBS:
                name = (table.name, fk.parent.name)
                if name in PROVENANCE_COLUMNS:
                    provenance.append(fk.parent)
                elif name in INPUT_COLUMNS:
                    inputs.append(fk.parent)
                else:
                    keep.append(fk.parent)
    return keep, provenance, inputs


def prune_finished_jobs(
    session_factory: sessionmaker[Session],
    *,
    older_than: datetime,
    batch_size: int = 1000,
    max_batches: int = 100,
) -> int:
    """Delete finished jobs that finished before ``older_than``, ``batch_size`` per
    transaction; returns how many were deleted.

    Never deleted: a job a row still references for its result (a transfer, an evaluation,
    a dataset export, a trained model: every foreign key to ``jobs.id`` except the
    :data:`PROVENANCE_COLUMNS`, which are cleared, and the :data:`INPUT_COLUMNS`, deleted with
    the job), a job with children left (children go
    first, so a parent goes in a later batch), or a child whose parent is unfinished.
    """
    if batch_size < 1:
        raise InvalidInput(f"batch_size must be >= 1, got {batch_size}")
    keep, provenance, inputs = _job_references()
    child = aliased(JOBS)
    parent = aliased(JOBS)
    conditions = [
        JOBS.c.status.in_(FINISHED_STATUSES),
        JOBS.c.finished_at < older_than,
        ~exists().where(child.c.parent_id == JOBS.c.id),
        ~exists().where(
            parent.c.id == JOBS.c.parent_id, parent.c.status.not_in(FINISHED_STATUSES)
        ),
        *(~exists().where(col == JOBS.c.id) for col in keep),
    ]
    deleted = 0
    for _ in range(max_batches):
        with session_factory() as session:
            ids = list(
                session.scalars(
                    select(JOBS.c.id).where(*conditions).order_by(JOBS.c.id).limit(batch_size)
                )
            )
            if not ids:
                break
            for col in provenance:
                session.execute(update(col.table).where(col.in_(ids)).values({col.name: None}))
            for col in inputs:
                session.execute(delete(col.table).where(col.in_(ids)))
            res = session.execute(
                delete(JOBS).where(
                    JOBS.c.id.in_(ids), JOBS.c.status.in_(FINISHED_STATUSES),
                    ~exists().where(child.c.parent_id == JOBS.c.id),
                )
            )
            session.commit()
        deleted += res.rowcount  # parents whose children went are leaves in the next batch
    if deleted:
        logger.info("pruned %d finished jobs older than %s", deleted, older_than.isoformat())
    return deleted
