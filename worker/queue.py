"""Queue operations on the ``jobs`` table: claim, lease sweep, parent settlement.

Every state change is a guarded ``UPDATE`` (status, worker, attempt) so concurrent workers
cannot both win; row locks are taken parent first, then child, to avoid deadlocks with
:func:`app.services.jobs.cancel_job`.
"""

from __future__ import annotations

import logging
import os
import secrets
import socket
from dataclasses import dataclass
from datetime import datetime, timedelta
from typing import Any

from sqlalchemy import func, select, update
from sqlalchemy.exc import SQLAlchemyError
from sqlalchemy.orm import Session, sessionmaker

from app.models.base import utcnow
from app.models.jobs import Job
from app.services.jobs import MAX_ERROR_CHARS, cancel_tree

logger = logging.getLogger("worker")

JOBS = Job.__table__


class JobLogger(logging.LoggerAdapter):
    """Prefix messages with ``[job <id> <task>]`` and put both into ``extra``."""

    def process(self, msg: Any, kwargs: Any) -> tuple[Any, Any]:
        extra = dict(self.extra or {})
        kwargs["extra"] = {**extra, **kwargs.get("extra", {})}
        return f"[job {extra.get('job_id')} {extra.get('task')}] {msg}", kwargs


def job_logger(job_id: int | None, task: str | None) -> JobLogger:
    return JobLogger(logger, {"job_id": job_id, "task": task})


def make_worker_id() -> str:
    return f"{socket.gethostname()[:80]}:{os.getpid()}:{secrets.token_hex(3)}"


@dataclass(frozen=True)
class ClaimedJob:
    """The fields of a claimed job row the worker needs."""

    id: int
    kind: str
    payload: dict[str, Any]
    attempts: int
    max_attempts: int
    priority: int
    parent_id: int | None
    created_by_id: int | None


# --------------------------------------------------------------------------- claim and sweep


def claim_next(
    session: Session, worker_id: str, lease_s: float, *, now: datetime | None = None
) -> ClaimedJob | None:
    """Claim the most urgent runnable job for ``worker_id`` and commit; None when none is due."""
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
    )


def sweep_expired_leases(
    session_factory: sessionmaker[Session], *, now: datetime | None = None
) -> int:
    """Re-queue (or fail, when attempts are used up) running jobs whose lease has expired.

    Returns the number of jobs changed. Safe to run from every worker at once: each change is a
    guarded UPDATE that only one of them wins.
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
        with session_factory() as session:
            try:
                if job.parent_id is not None:
                    lock_job(session, job.parent_id)
                guard = [
                    JOBS.c.id == job.id,
                    JOBS.c.status == "running",
                    JOBS.c.worker_id == job.worker_id,
                    JOBS.c.attempts == job.attempts,
                    JOBS.c.lease_expires_at < now,
                ]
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
                res = session.execute(
                    update(JOBS)
                    .where(*guard)
                    .values(worker_id=None, lease_expires_at=None, **values)
                )
                if res.rowcount != 1:
                    session.rollback()
                    continue
                if final and job.parent_id is not None:
                    settle_parent(session, job.parent_id, now)
                session.commit()
                changed += 1
                log.warning("lease expired (%s): %s", lost, values["status"])
            except SQLAlchemyError:
                session.rollback()
                log.exception("sweep failed for this job; will try again")
    return changed


def lock_job(session: Session, job_id: int) -> None:
    """Row-lock job ``job_id`` (PostgreSQL; SQLite already has one writer). Parents first."""
    session.execute(select(JOBS.c.id).where(JOBS.c.id == job_id).with_for_update())


def settle_parent(session: Session, parent_id: int, now: datetime) -> None:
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
    if any(counts.get(s, 0) for s in ("queued", "running", "waiting")):
        # a failed or cancelled child fails the parent at once
        bad = session.execute(
            select(JOBS.c.id, JOBS.c.kind, JOBS.c.status, JOBS.c.error_type, JOBS.c.error)
            .where(JOBS.c.parent_id == parent_id, JOBS.c.status.in_(("failed", "cancelled")))
            .order_by(JOBS.c.id)
            .limit(1)
        ).first()
        if bad is None:
            return
    else:
        bad = session.execute(
            select(JOBS.c.id, JOBS.c.kind, JOBS.c.status, JOBS.c.error_type, JOBS.c.error)
            .where(JOBS.c.parent_id == parent_id, JOBS.c.status != "succeeded")
            .order_by(JOBS.c.id)
            .limit(1)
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
                JOBS.c.parent_id == parent_id, JOBS.c.status.in_(("queued", "running", "waiting"))
            )
        )
    )
    if siblings:
        cancel_tree(session, siblings, now, reason=f"cancelled: parent {parent_id} failed")
    log.warning("parent failed: %s", detail)
