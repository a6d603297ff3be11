"""A worker thread inside the API process, for ``motionstyle serve`` on the embedded SQLite.

One thread claims and runs jobs exactly like ``motionstyle worker`` would (same loop, same
lease and heartbeat); it shares the API's session factory, so a request that queues a job
wakes it at once (:class:`worker.wakeup.LocalWakeup`, on SQLite too). Switching to separate
worker processes on PostgreSQL later changes nothing but where the loop runs. Signals stay
with the server; call :meth:`stop` on shutdown.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Mapping

from sqlalchemy.orm import Session, sessionmaker

from app.settings import Settings
from worker.loop import Worker
from worker.scheduler import RetrainScheduler
from worker.tasks import TaskRegistry, TaskTarget

logger = logging.getLogger("worker")


class InProcessWorker:
    """A :class:`worker.loop.Worker` running in a daemon thread."""

    def __init__(self, worker: Worker) -> None:
        self.worker = worker
        self.thread = threading.Thread(
            target=worker.run_forever, name=f"worker-{worker.worker_id}", daemon=True
        )

    @property
    def worker_id(self) -> str:
        return self.worker.worker_id

    def start(self) -> InProcessWorker:
        self.thread.start()
        return self

    def is_alive(self) -> bool:
        return self.thread.is_alive()

    def stop(self, timeout: float = 10.0) -> None:
        """Finish the current job (release it after ``timeout`` seconds) and join the thread."""
        self.worker.request_stop()
        self.thread.join(timeout)
        if self.thread.is_alive():
            logger.warning("in-process worker still busy after %.1f s; releasing its job", timeout)
            self.worker.request_stop(release=True)
            self.thread.join(timeout)


def start_in_process_worker(
    session_factory: sessionmaker[Session],
    settings: Settings,
    *,
    tasks: TaskRegistry | Mapping[str, TaskTarget] | None = None,
    with_scheduler: bool = True,
) -> InProcessWorker:
    """Start a worker thread on ``session_factory``; returns an object with ``.stop()``."""
    scheduler = RetrainScheduler(session_factory, settings) if with_scheduler else None
    worker = Worker(
        session_factory, settings, tasks=tasks, scheduler=scheduler, in_process=True
    )
    return InProcessWorker(worker).start()
