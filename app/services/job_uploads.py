"""Job uploads: bytes a request leaves for its job to read when it runs (``job_uploads``).

A request that queues work on a large body (a dataset zip) stores the body here in the
enqueuing transaction, so the job row stays small and any worker reads the same bytes; the
task reads it and drops it in its own transaction once used. The statements on the ``jobs``
table itself are :mod:`app.services.jobs`'s: its pruning deletes a job's upload with the job
(``job_uploads.job_id`` is one of its input columns), so an upload never outlives its job.
"""

from __future__ import annotations

from sqlalchemy import delete, select
from sqlalchemy.orm import Session

from app.tables.jobs import JobUpload

__all__ = ["attach_upload", "discard_upload", "read_upload"]


def attach_upload(session: Session, job_id: int, data: bytes) -> None:
    """Keep ``data`` for job ``job_id`` to read when it runs (flushes; the caller commits)."""
    session.add(JobUpload(job_id=job_id, data=data))
    session.flush()


def read_upload(session: Session, job_id: int) -> bytes | None:
    """The bytes attached to job ``job_id`` (None when there are none, or no longer)."""
    return session.scalar(select(JobUpload.data).where(JobUpload.job_id == job_id))


def discard_upload(session: Session, job_id: int) -> None:
    """Drop job ``job_id``'s upload once used (in the task's transaction)."""
    session.execute(delete(JobUpload).where(JobUpload.job_id == job_id))
