"""The context a task function receives: :class:`JobContext`.

Writing a task
--------------
A task is a plain function ``fn(ctx, payload) -> dict`` registered by name in
:mod:`worker.tasks`; ``payload`` is the task's model from :data:`app.schemas.tasks.TASK_PAYLOADS`,
already validated (a plain dict for a task without one). Services type ``ctx`` with the
protocol :class:`app.services.job_types.TaskContext`. The task does its database work through
``ctx.session`` (a fresh session for this job) and should **not** commit: the worker commits
the task's writes together with the job's completion in one transaction, so a job whose lease
was lost, or that was cancelled while running, leaves nothing behind. (A task that must commit
part-way, e.g. to free memory, may do so; it must then be idempotent, which every task has to
be anyway because a crashed attempt is run again.) The returned dict is stored as
``jobs.result``.

- ``ctx.progress(fraction, message)`` records progress (0..1) in a separate short transaction,
  so the API sees it while the job runs; calls are throttled, call it as often as you like.
- ``ctx.check_cancelled()`` raises :class:`app.services.job_types.JobCancelled` when someone
  asked to cancel the job (or :class:`app.services.job_types.JobReleased` when the worker is
  shutting down or lost the lease). Call it between units of work; the worker then rolls back
  the task's writes.

Parent / children (chunked scale-out work)
------------------------------------------
Work that splits into independent chunks runs as one parent job plus child jobs that any
worker may claim in parallel::

    def build_matrix(ctx: TaskContext, payload: MatchingPayload) -> dict:
        if not ctx.resumed:                                   # first call: fan out
            chunks = [{"rows": [i, min(i + 64, n)]} for i in range(0, n, 64)]
            ctx.spawn_children("matching.ssd_chunk", chunks)
            return WAIT_FOR_CHILDREN
        parts = ctx.children_results()                        # second call: fan in
        return {"n_chunks": len(parts), ...}

1. ``ctx.spawn_children(kind, payloads)`` adds one child job per payload (same priority and
   creator as the parent) in the parent's transaction, and returns their ids.
2. Returning :data:`app.services.job_types.WAIT_FOR_CHILDREN` commits the children and puts the
   parent in status ``waiting`` (no lease, no worker).
3. When the last child succeeds, the parent goes back to ``queued`` and its function is called
   again, now with ``ctx.resumed`` true; ``ctx.children_results()`` returns the children's
   results in spawn order. A resume is not a new attempt.
4. When a child fails for good (retries exhausted) or is cancelled, the parent fails with
   ``error_type = "ChildFailed"`` and the child's message; its other unfinished children are
   cancelled. Cancelling the parent cancels its unfinished children.

A resumed parent may spawn a further round only with ``another_round=True`` (sequential
stages, as ``demo.prepare`` runs matching, then blends, then training);
``ctx.children_results()`` then lists every earlier round's children in spawn order. Without
it, spawning on a resumed parent is refused (a task that forgets to check ``resumed`` would
otherwise fan out for ever).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Iterable, Mapping
from typing import Any

from sqlalchemy.orm import Session, sessionmaker

from app.errors import InvalidInput
from app.schemas.tasks import TaskPayload
from app.services import jobs
from app.services.job_types import ClaimedJob, JobCancelled, JobReleased, LeaseCheck
from app.settings import Settings

PROGRESS_MIN_INTERVAL_S = 0.5
CANCEL_POLL_INTERVAL_S = 0.5


class JobContext:
    """The worker's :class:`app.services.job_types.TaskContext`.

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
        The stored payload (JSON form).
    attempt : int
        1-based attempt number.
    worker_id : str
    """

    def __init__(
        self,
        *,
        session: Session,
        settings: Settings,
        job: ClaimedJob,
        session_factory: sessionmaker[Session],
        stop_event: threading.Event | None = None,
        clock: Any = time.monotonic,
    ) -> None:
        self.session = session
        self.settings = settings
        self.job_id = job.id
        self.kind = job.kind
        self.payload = job.payload
        self.worker_id = job.worker_id
        self.attempt = job.attempts
        self.priority = job.priority
        self.created_by_id = job.created_by_id
        self.lease = job.lease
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

    def _take(self, check: LeaseCheck) -> None:
        if check.lost:
            self._lost = True
        if check.cancel_requested:
            self._cancel_requested = True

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
        if self._task_holds_sqlite_write_lock():
            return False
        check = jobs.report_progress(self._factory, self.lease, value, message)
        self._take(check)
        return check.written

    def _task_holds_sqlite_write_lock(self) -> bool:
        """SQLite allows one writer: while the task's own transaction has written, another
        connection's write could only wait for it, so progress is not written then."""
        if not self.session.in_transaction():
            return False
        conn = self.session.connection()
        if conn.dialect.name != "sqlite":
            return False
        return bool(getattr(conn.connection.dbapi_connection, "in_transaction", False))

    # -- cancellation ------------------------------------------------------------------------

    def check_cancelled(self) -> None:
        """Raise ``JobCancelled`` / ``JobReleased`` if the job must stop now."""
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
            self._take(jobs.check_lease(self._factory, self.lease))
        if self._lost:
            raise JobReleased(f"job {self.job_id}: worker {self.worker_id} lost its lease")
        if self._cancel_requested:
            raise JobCancelled(f"job {self.job_id} was cancelled")

    # -- parent / children -------------------------------------------------------------------

    @property
    def resumed(self) -> bool:
        """True when this call follows the completion of children spawned earlier."""
        if self._resumed is None:
            self._resumed = bool(jobs.count_children(self.session, self.job_id)) and not (
                self._spawned
            )
        return self._resumed

    def spawn_children(
        self,
        kind: str,
        payloads: Iterable[TaskPayload | Mapping[str, Any]],
        *,
        priority: int | None = None,
        max_attempts: int | None = None,
        another_round: bool = False,
    ) -> list[int]:
        """Add one child job per payload (committed with the parent); return their ids.

        Return ``WAIT_FOR_CHILDREN`` afterwards. See the module docstring.
        """
        if self.resumed and not another_round:
            raise InvalidInput(
                f"job {self.job_id} already has children; one fan-out round per parent "
                "unless another_round=True"
            )
        items = list(payloads)
        if not items:
            raise InvalidInput(f"job {self.job_id}: spawn_children needs at least one payload")
        ids: list[int] = []
        for item in items:
            child = jobs.enqueue_job(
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
        return jobs.children_results(self.session, self.job_id)
