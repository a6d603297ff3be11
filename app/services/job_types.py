"""What a task, the worker and the job module pass between them: no SQL.

:mod:`app.services.jobs` owns every statement on the ``jobs`` table; this module holds the
values and contracts around those statements, so a task, a service that defines one, or the
worker can name them without reaching for the table:

- what a task sees: the :class:`TaskContext` protocol (the worker's implementation is
  :class:`worker.context.JobContext`), the :data:`WAIT_FOR_CHILDREN` answer, and the
  :class:`JobCancelled` / :class:`JobReleased` stops raised by ``ctx.check_cancelled()``;
- what the worker holds of a running job: the :class:`ClaimedJob` a claim returns, its
  :class:`Lease` (the ownership token the job module's guard compares), and the
  :class:`LeaseCheck` a guarded side write answers;
- the job logger (:func:`job_logger`), whose lines carry the job id and task name.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any, NamedTuple, Protocol

from sqlalchemy.orm import Session

from app.schemas.tasks import TaskPayload
from app.settings import Settings

__all__ = [
    "ClaimedJob",
    "JobCancelled",
    "JobReleased",
    "Lease",
    "LeaseCheck",
    "TaskContext",
    "WAIT_FOR_CHILDREN",
    "job_logger",
    "logger",
]

#: The worker's log: the job module, the loop and the job logger write here.
logger = logging.getLogger("worker")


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
    """Raised by ``ctx.check_cancelled()`` when cancellation was requested."""


class JobReleased(Exception):
    """Raised by ``ctx.check_cancelled()`` when this worker must give the job up.

    Either the worker is shutting down (the job is put back in the queue) or its lease was
    taken over by another worker (nothing is written).
    """


class TaskContext(Protocol):
    """What a task function receives besides its payload (see :mod:`worker.context`).

    ``session`` is a fresh session for the job; do not commit it: the worker commits the
    task's writes together with the job's completion, guarded by the lease.
    """

    session: Session
    settings: Settings
    job_id: int
    attempt: int
    worker_id: str
    created_by_id: int | None

    @property
    def resumed(self) -> bool: ...

    def progress(self, fraction: float, message: str = "", *, force: bool = False) -> bool: ...

    def check_cancelled(self) -> None: ...

    def spawn_children(
        self,
        kind: str,
        payloads: Iterable[TaskPayload | Mapping[str, Any]],
        *,
        priority: int | None = None,
        max_attempts: int | None = None,
        another_round: bool = False,
    ) -> list[int]: ...

    def children_results(self) -> list[dict[str, Any]]: ...


def job_logger(job_id: int | None, task: str | None) -> logging.LoggerAdapter:
    """A logger whose lines start ``[job <id> <task>]`` and carry both in ``extra``."""
    return _JobLogger(logger, {"job_id": job_id, "task": task})


class _JobLogger(logging.LoggerAdapter):
    def process(self, msg: Any, kwargs: Any) -> tuple[Any, Any]:
        extra = dict(self.extra or {})
        kwargs["extra"] = {**extra, **kwargs.get("extra", {})}
        return f"[job {extra.get('job_id')} {extra.get('task')}] {msg}", kwargs


# --------------------------------------------------------------------------- the claim


@dataclass(frozen=True)
class Lease:
    """The ownership token of a running job: which worker claimed which attempt."""

    job_id: int
    worker_id: str
    attempt: int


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
    worker_id: str

    @property
    def lease(self) -> Lease:
        return Lease(self.id, self.worker_id, self.attempts)


class LeaseCheck(NamedTuple):
    """Answer of a guarded side write: was it written, and what the row says."""

    written: bool
    lost: bool
    cancel_requested: bool
