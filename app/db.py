"""Engine and session-factory builders. Nothing connects at import time."""

from __future__ import annotations

import threading
import time
from typing import Any

from sqlalchemy import Engine, create_engine, event
from sqlalchemy.exc import DisconnectionError
from sqlalchemy.orm import Session, sessionmaker

from app.settings import Settings

# More connections than the API has threads (app.main.THREAD_POOL_SIZE) plus the
# in-process worker's, so a request holding a connection never waits for a thread held by
# a request waiting for a connection.
POOL_SIZE = 10
POOL_OVERFLOW = 30
SQLITE_BUSY_TIMEOUT_S = 30.0
# a pooled server connection unused this long is tested before a request gets it
PING_AFTER_IDLE_S = 2.0
# statements before which the sqlite3 module opens a write transaction
_SQLITE_WRITES = ("INSERT", "UPDATE", "DELETE", "REPLACE")


class SqliteWriterLock:
    """One write transaction at a time per engine, queued in Python.

    SQLite lets one writer in at a time; a second one waits in SQLite's busy handler,
    which polls with sleeps growing to 100 ms, so under contention some writes waited
    hundreds of milliseconds for a lock that had been free for most of that time (the
    p99 of label submissions with 10 experts). Here a connection takes this lock before
    its first INSERT/UPDATE/DELETE (where the sqlite3 module begins its transaction) and
    gives it back as it issues COMMIT or ROLLBACK, or when the pool resets the connection;
    waiting threads wake as soon as it is free (one that starts writing before that COMMIT
    has finished waits briefly in SQLite's busy handler). Reads never take it (WAL readers
    do not block). After ``SQLITE_BUSY_TIMEOUT_S`` without the lock a writer goes on
    without it, and SQLite's own busy timeout decides, as before. Other processes on the
    same file are still arbitrated by SQLite alone.
    """

    _KEY = "motionstyle_writer_lock"

    def __init__(self, engine: Engine) -> None:
        self._lock = threading.Lock()
        event.listen(engine, "before_cursor_execute", self._before_execute)
        event.listen(engine, "commit", self._release_connection)
        event.listen(engine, "rollback", self._release_connection)
        event.listen(engine.pool, "reset", self._release_on_reset)
        event.listen(engine.pool, "close", self._release_on_close)

    def _before_execute(self, conn, _cursor, statement: str, *_args: Any) -> None:
        info = conn.info
        if info.get(self._KEY) or not statement.lstrip()[:7].upper().startswith(_SQLITE_WRITES):
            return
        info[self._KEY] = self._lock.acquire(timeout=SQLITE_BUSY_TIMEOUT_S)

    def _release(self, info: dict) -> None:
        if info.pop(self._KEY, False):
            self._lock.release()

    def _release_connection(self, conn) -> None:
        self._release(conn.info)

    # the pool's event signatures, exactly: SQLAlchemy 2 warns about (and, with warnings
    # as errors, fails) a listener whose arguments look like the pre-2.0 ``reset`` ones
    def _release_on_reset(self, _dbapi_conn, record, _reset_state) -> None:
        self._release(record.info)

    def _release_on_close(self, _dbapi_conn, record) -> None:
        self._release(record.info)


def build_engine(url: str, *, echo: bool = False) -> Engine:
    """Create an engine; SQLite gets WAL, foreign keys and a busy timeout."""
    if url.startswith("sqlite"):
        in_memory = url in ("sqlite://", "sqlite:///:memory:") or "mode=memory" in url
        pool = {} if in_memory else {"pool_size": POOL_SIZE, "max_overflow": POOL_OVERFLOW}
        engine = create_engine(
            url,
            echo=echo,
            connect_args={"check_same_thread": False, "timeout": SQLITE_BUSY_TIMEOUT_S},
            **pool,
        )
        SqliteWriterLock(engine)

        @event.listens_for(engine, "connect")
        def _sqlite_pragmas(dbapi_conn, _record) -> None:  # pragma: no cover - trivial
            cur = dbapi_conn.cursor()
            cur.execute("PRAGMA foreign_keys=ON")
            cur.execute("PRAGMA journal_mode=WAL")
            # in WAL mode NORMAL is crash-safe (no corruption); only the last commits
            # before a power loss can be lost, and commits stop paying an fsync each
            cur.execute("PRAGMA synchronous=NORMAL")
            cur.execute(f"PRAGMA busy_timeout={int(SQLITE_BUSY_TIMEOUT_S * 1000)}")
            cur.close()

        return engine
    engine = create_engine(url, echo=echo, pool_size=POOL_SIZE, max_overflow=POOL_OVERFLOW)
    ping_idle_connections(engine)
    return engine


def ping_idle_connections(engine: Engine, idle_s: float = PING_AFTER_IDLE_S) -> None:
    """Test a pooled connection on checkout only when it sat unused for ``idle_s``.

    SQLAlchemy's ``pool_pre_ping`` sends a ``SELECT 1`` on every checkout: one more round
    trip on every request, although a connection checked in milliseconds ago is as alive
    as one can know. A connection that sat idle (the server may have restarted, or a
    firewall dropped it) is tested here the same way; if the test fails the pool throws
    the connection away and checks out a fresh one (``DisconnectionError``), so the
    request does not see it. A connection that dies while in busy use still fails its
    statement once; SQLAlchemy then invalidates the whole pool.
    """

    @event.listens_for(engine.pool, "checkin")
    def _checked_in(_dbapi_conn, record) -> None:
        record.info["checked_in_at"] = time.monotonic()

    @event.listens_for(engine.pool, "checkout")
    def _checked_out(dbapi_conn, record, _proxy) -> None:
        since = record.info.get("checked_in_at")
        if since is None or time.monotonic() - since < idle_s:
            return  # new (just connected) or recently used
        try:
            cur = dbapi_conn.cursor()
            try:
                cur.execute("SELECT 1")
            finally:
                cur.close()
            dbapi_conn.rollback()  # the test opened a transaction; end it
        except Exception as exc:
            raise DisconnectionError(f"pooled connection idle {idle_s:g} s is gone") from exc


def engine_from_settings(settings: Settings) -> Engine:
    if settings.is_sqlite:
        settings.var_dir.mkdir(parents=True, exist_ok=True)
    return build_engine(settings.resolved_database_url)


def build_session_factory(engine: Engine) -> sessionmaker[Session]:
    return sessionmaker(bind=engine, expire_on_commit=False, autoflush=False)

