"""How an idle worker waits for the next job: polling, LISTEN/NOTIFY, or an in-process event.

Every wait ends after ``timeout`` seconds at the latest (the polling fallback: a job whose
wake-up was missed is claimed one poll interval later) and as soon as the worker is asked to
stop. What may end it sooner:

``PostgresWakeup``
    A connection of its own that ``LISTEN``\\s on :data:`app.services.jobs.NOTIFY_CHANNEL`;
    :func:`app.services.jobs.enqueue_job` notifies inside the enqueuing transaction, so the
    worker wakes when that commits. Pending notifications are consumed together, so a burst
    costs one extra (empty) claim, not one per job. If the connection breaks, waits fall back
    to polling and the connection is opened again at a later wait.
``LocalWakeup``
    A :class:`threading.Event` set after a commit that queued a job on the same session factory
    (the in-process worker of ``motionstyle serve``, on SQLite too).
``PollingWakeup``
    Only the timeout (SQLite with separate worker processes).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

from sqlalchemy.engine import Engine
from sqlalchemy.orm import Session, sessionmaker

from app.services.jobs import NOTIFY_CHANNEL, on_jobs_committed

logger = logging.getLogger("worker")

LISTEN_SLICE_S = 0.1  # a LISTEN wait checks the stop flag this often
RECONNECT_AFTER_S = 5.0


class PollingWakeup:
    """Wait for the timeout (or a stop)."""

    def __init__(self, stop_event: threading.Event) -> None:
        self.stop_event = stop_event

    def wait(self, timeout: float) -> bool:
        """Wait up to ``timeout`` s; True when woken before it (never, here)."""
        self.stop_event.wait(timeout)
        return False

    def close(self) -> None:
        pass


class LocalWakeup(PollingWakeup):
    """Wake when a session of ``session_factory`` commits a new job (same process)."""

    def __init__(self, stop_event: threading.Event, session_factory: sessionmaker[Session]):
        super().__init__(stop_event)
        self.event = threading.Event()
        self._remove: Callable[[], None] | None = on_jobs_committed(session_factory, self.set)

    def set(self) -> None:
        self.event.set()

    def wait(self, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while not self.stop_event.is_set():
            left = deadline - time.monotonic()
            if left <= 0:
                return False
            if self.event.wait(min(left, LISTEN_SLICE_S)):
                self.event.clear()
                return True
        return False

    def close(self) -> None:
        if self._remove is not None:
            self._remove()
            self._remove = None


class PostgresWakeup(PollingWakeup):
    """Wake on ``NOTIFY motionstyle_jobs`` (see the module notes)."""

    def __init__(self, stop_event: threading.Event, engine: Engine) -> None:
        super().__init__(stop_event)
        self._conninfo = engine.url.set(drivername="postgresql").render_as_string(
            hide_password=False
        )
        self._conn = None
        self._retry_at = 0.0
        self._connect()

    def _connect(self) -> None:
        import psycopg

        try:
            conn = psycopg.connect(self._conninfo, autocommit=True)
            conn.execute(f"LISTEN {NOTIFY_CHANNEL}")
        except psycopg.Error as exc:
            logger.warning("LISTEN %s failed (%s); polling until it works", NOTIFY_CHANNEL, exc)
            self._conn = None
            self._retry_at = time.monotonic() + RECONNECT_AFTER_S
            return
        self._conn = conn

    def wait(self, timeout: float) -> bool:
        import psycopg

        if self._conn is None:
            if time.monotonic() < self._retry_at:
                return super().wait(timeout)
            self._connect()
            if self._conn is None:
                return super().wait(timeout)
        deadline = time.monotonic() + timeout
        try:
            while not self.stop_event.is_set():
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                woken = False
                for _ in self._conn.notifies(timeout=min(left, LISTEN_SLICE_S)):
                    woken = True
                    break
                if woken:
                    # consume whatever else is pending: one claim serves the whole burst
                    for _ in self._conn.notifies(timeout=0):
                        pass
                    return True
        except psycopg.Error as exc:
            logger.warning("LISTEN connection lost (%s); polling meanwhile", exc)
            self.close()
            self._retry_at = time.monotonic() + RECONNECT_AFTER_S
        return False

    def close(self) -> None:
        if self._conn is not None:
            try:
                self._conn.close()
            except Exception:  # noqa: BLE001 - closing a broken connection
                pass
            self._conn = None


def make_wakeup(
    stop_event: threading.Event,
    session_factory: sessionmaker[Session],
    *,
    enabled: bool = True,
    in_process: bool = False,
) -> PollingWakeup:
    """The best wake-up for this database: LISTEN/NOTIFY on PostgreSQL, an in-process event
    for a worker thread sharing the API's session factory, else polling."""
    if not enabled:
        return PollingWakeup(stop_event)
    engine = session_factory.kw.get("bind")
    if isinstance(engine, Engine) and engine.dialect.name == "postgresql":
        return PostgresWakeup(stop_event, engine)
    if in_process:
        return LocalWakeup(stop_event, session_factory)
    return PollingWakeup(stop_event)
