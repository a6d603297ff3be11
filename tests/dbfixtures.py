"""Database fixtures shared by the service, API and worker tests.

- ``db_url``: a migrated database per test session, parametrised over SQLite (a file in a
  temporary directory) and PostgreSQL (``CREATE DATABASE ms_test_<random>`` on the server of
  ``postgres_admin_url``, dropped at the end), so parallel runs never collide. PostgreSQL
  cases carry the ``postgres`` marker.
- ``engine`` / ``session_factory``: one per database and test session.
- ``db`` (alias ``session``): a session for arranging and asserting, which factory_boy
  factories use; every table is emptied after the test (rows are committed by the code
  under test, also from other threads, so transactions are not rolled back).
- ``app`` / ``client``: ``create_app`` on that database (no worker, no demo, no automatic
  first admin) and a ``TestClient`` that returns 500s instead of raising.
- ``live_server``: the app served by uvicorn on 127.0.0.1 in a thread (real concurrency).
- ``admin``, ``expert``, ``expert2``, ``client_user``: users with their tokens and headers.
"""

from __future__ import annotations

import uuid
from collections.abc import Iterator
from dataclasses import dataclass

import pytest
import sqlalchemy as sa
from sqlalchemy.engine import make_url
from sqlalchemy.orm import Session, sessionmaker

from app.db import build_engine, build_session_factory
from app.migrate import migrate
from app.settings import Settings
from app.tables import Base

# The server secret of ``test_settings``: tokens made by ``make_user`` are keyed with it.
TEST_SECRET_KEY = "test-secret-key-not-for-production-0123456789"
BACKENDS = ["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)]


def create_postgres_database(admin_url: str) -> str:
    """Create a uniquely named empty database on the server; return its URL."""
    name = f"ms_test_{uuid.uuid4().hex[:12]}"
    admin = sa.create_engine(admin_url, isolation_level="AUTOCOMMIT")
    try:
        with admin.connect() as conn:
            conn.execute(sa.text(f'CREATE DATABASE "{name}"'))
    finally:
        admin.dispose()
    return make_url(admin_url).set(database=name).render_as_string(hide_password=False)


def drop_postgres_database(admin_url: str, url: str) -> None:
    name = make_url(url).database
    admin = sa.create_engine(admin_url, isolation_level="AUTOCOMMIT")
    try:
        with admin.connect() as conn:
            conn.execute(sa.text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
    finally:
        admin.dispose()


@pytest.fixture(scope="session", params=BACKENDS)
def db_url(request: pytest.FixtureRequest, tmp_path_factory) -> Iterator[str]:
    if request.param == "sqlite":
        url = f"sqlite:///{tmp_path_factory.mktemp('sqlite') / 'test.db'}"
        migrate(url)
        yield url
        return
    admin_url = request.getfixturevalue("postgres_admin_url")
    url = create_postgres_database(admin_url)
    try:
        migrate(url)
        yield url
    finally:
        drop_postgres_database(admin_url, url)


@pytest.fixture(scope="session")
def engine(db_url: str) -> Iterator[sa.Engine]:
    eng = build_engine(db_url)
    yield eng
    eng.dispose()


@pytest.fixture(scope="session")
def session_factory(engine: sa.Engine) -> sessionmaker[Session]:
    return build_session_factory(engine)


def empty_all_tables(engine: sa.Engine) -> None:
    with engine.begin() as conn:
        for table in reversed(Base.metadata.sorted_tables):
            conn.execute(table.delete())


@pytest.fixture
def db(engine: sa.Engine, session_factory: sessionmaker[Session]) -> Iterator[Session]:
    """A session for arranging and asserting, bound to the factories; every table is
    emptied after the test."""
    from tests import factories

    s = session_factory()
    factories.bind(s)
    try:
        yield s
    finally:
        factories.bind(None)
        s.rollback()
        s.close()
        empty_all_tables(engine)


@pytest.fixture
def session(db: Session) -> Session:
    return db


@pytest.fixture
def test_settings(db_url: str, tmp_path) -> Settings:
    return Settings(
        database_url=db_url,
        environment="test",
        secret_key=TEST_SECRET_KEY,
        var_dir=tmp_path / "var",
        in_process_worker=False,
        seed_demo=False,
    )


@pytest.fixture
def app(db: Session, session_factory: sessionmaker[Session], test_settings: Settings):
    from app.main import create_app

    return create_app(test_settings, session_factory=session_factory, bootstrap_admin=False)


@pytest.fixture
def client(app):
    from fastapi.testclient import TestClient

    with TestClient(app, raise_server_exceptions=False) as c:
        yield c


@pytest.fixture
def live_server(app) -> Iterator[str]:
    """``app`` served by uvicorn on 127.0.0.1 (a free port) in a thread; yields the URL."""
    import socket
    import threading
    import time

    import uvicorn

    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    server = uvicorn.Server(uvicorn.Config(app, log_level="warning", access_log=False))
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    deadline = time.monotonic() + 20
    while not server.started:
        if time.monotonic() > deadline or not thread.is_alive():
            raise RuntimeError("the test server did not start")
        time.sleep(0.02)
    try:
        yield f"http://127.0.0.1:{port}"
    finally:
        server.should_exit = True
        thread.join(timeout=20)
        sock.close()


@dataclass
class AuthUser:
    id: int
    name: str
    role: str
    token: str

    @property
    def headers(self) -> dict[str, str]:
        return {"Authorization": f"Bearer {self.token}"}


def make_user(
    factory: sessionmaker[Session], name: str, role: str, secret: str | None = None
) -> AuthUser:
    """A user with an API token keyed by ``secret`` (default: ``TEST_SECRET_KEY``, the
    secret of ``test_settings``)."""
    from app.services.users import create_user

    with factory() as s:
        user, token = create_user(s, name, role, secret=secret or TEST_SECRET_KEY)
        assert token is not None
        return AuthUser(id=user.id, name=user.name, role=user.role, token=token)


@pytest.fixture
def admin(db, session_factory) -> AuthUser:
    return make_user(session_factory, "root", "admin")


@pytest.fixture
def expert(db, session_factory) -> AuthUser:
    return make_user(session_factory, "expert1", "expert")


@pytest.fixture
def expert2(db, session_factory) -> AuthUser:
    return make_user(session_factory, "expert2", "expert")


@pytest.fixture
def client_user(db, session_factory) -> AuthUser:
    return make_user(session_factory, "client1", "client")
