"""The heartbeat thread: keeps the current job's lease and the worker's own row fresh."""

from __future__ import annotations

import logging
import threading
from typing import TYPE_CHECKING

from sqlalchemy.exc import SQLAlchemyError

from app.services import jobs
from app.tables.base import utcnow
from worker.context import JobContext

if TYPE_CHECKING:
    from worker.loop import Worker

logger = logging.getLogger("worker")

HEARTBEAT_BUSY_TIMEOUT_MS = 2000  # SQLite: never wait long on a task holding the write lock


class Heartbeat(threading.Thread):
    """Every ``heartbeat_interval_s``: extend the current job's lease (telling its context
    when the lease was lost or cancellation requested) and record that the worker is alive."""

    def __init__(self, worker: Worker) -> None:
        super().__init__(name=f"heartbeat-{worker.worker_id}", daemon=True)
        self.worker = worker
        self._stop_event = threading.Event()
        self._lock = threading.Lock()
        self._current: JobContext | None = None

    def set_current(self, ctx: JobContext | None) -> None:
        with self._lock:
            self._current = ctx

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
            ctx = self._current
        now = utcnow()
        w = self.worker
        with w.session_factory() as session:
            conn = session.connection()
            sqlite = conn.dialect.name == "sqlite"
            if sqlite:
                conn.exec_driver_sql(f"PRAGMA busy_timeout={HEARTBEAT_BUSY_TIMEOUT_MS}")
            try:
                if ctx is not None:
                    check = jobs.extend_lease(conn, ctx.lease, w.settings.lease_s, now)
                    if check.lost:
                        ctx.mark_lost()
                    elif check.cancel_requested:
                        ctx.mark_cancel_requested()
                w.write_state(conn, now, ctx.job_id if ctx is not None else None)
            finally:
                if sqlite:
                    conn.exec_driver_sql(f"PRAGMA busy_timeout={jobs.DEFAULT_BUSY_TIMEOUT_MS}")
            session.commit()
