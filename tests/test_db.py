"""The engine builders: SQLite's in-process writer lock."""

from __future__ import annotations

import threading
import time

import sqlalchemy as sa

from app.db import build_engine


def _engine(tmp_path):
    engine = build_engine(f"sqlite:///{tmp_path / 'w.db'}")
    with engine.begin() as conn:
        conn.execute(sa.text("CREATE TABLE t (x INTEGER)"))
    return engine


def _write_and_roll_back(engine) -> None:
    with engine.connect() as conn:
        conn.execute(sa.text("INSERT INTO t VALUES (0)"))  # needs the writer lock
        conn.rollback()


def test_the_lock_is_given_back_on_commit_rollback_and_return_to_the_pool(tmp_path):
    engine = _engine(tmp_path)
    try:
        with engine.connect() as conn:
            conn.execute(sa.text("INSERT INTO t VALUES (1)"))
            conn.commit()
        with engine.connect() as conn:
            conn.execute(sa.text("INSERT INTO t VALUES (2)"))
            conn.rollback()
        with engine.connect() as conn:  # returned to the pool mid-transaction
            conn.execute(sa.text("INSERT INTO t VALUES (3)"))
        done = threading.Event()
        worker = threading.Thread(target=lambda: (_write_and_roll_back(engine), done.set()))
        worker.start()
        assert done.wait(5), "a later writer waited: the lock was not given back"
        worker.join()
        with engine.connect() as conn:
            assert conn.execute(sa.text("SELECT x FROM t")).scalars().all() == [1]
    finally:
        engine.dispose()


def test_a_second_writer_waits_for_the_first_and_both_commit(tmp_path):
    engine = _engine(tmp_path)
    order: list[str] = []
    first_holds = threading.Event()

    def first():
        with engine.connect() as conn:
            conn.execute(sa.text("INSERT INTO t VALUES (1)"))
            first_holds.set()
            time.sleep(0.3)
            order.append("first commits")
            conn.commit()

    def second():
        first_holds.wait(5)
        with engine.connect() as conn:
            assert conn.execute(sa.text("SELECT count(*) FROM t")).scalar() == 0  # reads pass
            conn.execute(sa.text("INSERT INTO t VALUES (2)"))
            order.append("second wrote")
            conn.commit()

    try:
        threads = [threading.Thread(target=first), threading.Thread(target=second)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(10)
        assert order == ["first commits", "second wrote"]
        with engine.connect() as conn:
            assert sorted(conn.execute(sa.text("SELECT x FROM t")).scalars()) == [1, 2]
    finally:
        engine.dispose()


def test_returning_a_connection_to_the_pool_resets_it_cleanly(tmp_path, caplog):
    """The writer lock's pool listeners take the pool's own arguments: a reset that raised
    (SQLAlchemy 2 warns about listeners with pre-2.0 arguments) was logged and skipped."""
    engine = _engine(tmp_path)
    try:
        with caplog.at_level("ERROR", logger="sqlalchemy.pool"):
            for _ in range(3):
                with engine.connect() as conn:
                    conn.execute(sa.text("INSERT INTO t VALUES (5)"))
                    conn.commit()
                    conn.execute(sa.text("SELECT count(*) FROM t")).scalar()
        assert not [r for r in caplog.records if "reset" in r.getMessage()], caplog.text
        _write_and_roll_back(engine)  # the lock is free again
    finally:
        engine.dispose()


# --- PostgreSQL: which pooled connections are tested on checkout -------------------------


def _pid(conn) -> int:
    return conn.execute(sa.text("SELECT pg_backend_pid()")).scalar_one()


def _terminate(admin_url: str, pid: int) -> None:
    """End backend ``pid`` and wait until the server has let it go.

    Each check runs in a transaction of its own: PostgreSQL takes one snapshot of
    ``pg_stat_activity`` per transaction, so polling inside one would watch a backend
    that has long gone. The server's own wait (``pg_terminate_backend`` with a timeout)
    does the waiting; the deadline only bounds a test that would otherwise hang."""
    admin = sa.create_engine(admin_url, isolation_level="AUTOCOMMIT")
    try:
        with admin.connect() as conn:
            conn.execute(sa.text("SELECT pg_terminate_backend(:p, 60000)"), {"p": pid})
            deadline = time.monotonic() + 60.0
            while time.monotonic() < deadline:
                gone = conn.execute(
                    sa.text("SELECT count(*) = 0 FROM pg_stat_activity WHERE pid = :p"),
                    {"p": pid},
                ).scalar_one()
                if gone:
                    return
                time.sleep(0.01)
        raise AssertionError(f"backend {pid} still there after 60 s")
    finally:
        admin.dispose()


def _pool_of_one(url: str, idle_s: float):
    from app.db import ping_idle_connections

    engine = sa.create_engine(url, pool_size=1, max_overflow=0)
    ping_idle_connections(engine, idle_s=idle_s)
    return engine


def test_an_idle_pooled_connection_that_died_is_replaced_unseen(postgres_admin_url):
    engine = _pool_of_one(postgres_admin_url, idle_s=0.0)  # every reuse counts as idle
    try:
        with engine.connect() as conn:
            first = _pid(conn)
        _terminate(postgres_admin_url, first)
        with engine.connect() as conn:  # the test fails, the pool reconnects
            assert _pid(conn) != first
    finally:
        engine.dispose()


def test_a_recently_used_connection_is_not_tested_again(postgres_admin_url):
    """The saving: no round trip before a connection checked in moments ago. Shown by its
    cost: a connection killed while briefly back in the pool fails its next statement."""
    from sqlalchemy.exc import OperationalError

    engine = _pool_of_one(postgres_admin_url, idle_s=3600.0)
    try:
        with engine.connect() as conn:
            first = _pid(conn)
        with engine.connect() as conn:
            assert _pid(conn) == first  # the same connection, no test in between
        _terminate(postgres_admin_url, first)
        with engine.connect() as conn:
            try:
                _pid(conn)
            except OperationalError:
                pass
            else:
                raise AssertionError("a recently used connection was tested on checkout")
        with engine.connect() as conn:  # after the failure the pool starts afresh
            assert _pid(conn) != first
    finally:
        engine.dispose()


def test_the_service_engine_replaces_a_connection_idle_past_its_threshold(
    postgres_admin_url, monkeypatch
):
    import app.db as db

    engine = build_engine(postgres_admin_url)
    try:
        with engine.connect() as conn:
            first = _pid(conn)
        _terminate(postgres_admin_url, first)
        later = time.monotonic() + db.PING_AFTER_IDLE_S + 1.0
        monkeypatch.setattr(db.time, "monotonic", lambda: later)
        with engine.connect() as conn:
            assert _pid(conn) != first
    finally:
        engine.dispose()
