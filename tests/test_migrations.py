"""Migrations: empty -> head -> one step down -> head on both databases; the models match."""

from __future__ import annotations

import pytest
import sqlalchemy as sa
from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext
from alembic.script import ScriptDirectory

from app.db import build_engine
from app.migrate import alembic_config, current_revision, downgrade, migrate
from app.models import Base
from tests.dbfixtures import create_postgres_database, drop_postgres_database


@pytest.fixture(params=["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)])
def empty_db_url(request, tmp_path):
    if request.param == "sqlite":
        yield f"sqlite:///{tmp_path / 'empty.db'}"
        return
    admin_url = request.getfixturevalue("postgres_admin_url")
    url = create_postgres_database(admin_url)
    try:
        yield url
    finally:
        drop_postgres_database(admin_url, url)


def _tables(url: str) -> set[str]:
    engine = build_engine(url)
    try:
        return set(sa.inspect(engine).get_table_names())
    finally:
        engine.dispose()


def _diff(url: str) -> list:
    engine = build_engine(url)
    try:
        with engine.connect() as conn:
            ctx = MigrationContext.configure(
                conn, opts={"compare_type": True, "compare_server_default": True}
            )
            return compare_metadata(ctx, Base.metadata)
    finally:
        engine.dispose()


def test_upgrade_downgrade_upgrade_and_no_autogenerate_diff(empty_db_url):
    url = empty_db_url
    script = ScriptDirectory.from_config(alembic_config(url))
    head = script.get_current_head()
    assert current_revision(url) is None
    migrate(url)
    assert current_revision(url) == head
    assert set(Base.metadata.tables) <= _tables(url)
    assert _diff(url) == []
    downgrade(url)  # one step
    down = script.get_revision(head).down_revision
    assert current_revision(url) == down
    if down is None:
        assert _tables(url) <= {"alembic_version"}
    migrate(url)
    assert current_revision(url) == head
    assert _diff(url) == []
    downgrade(url, "base")
    assert _tables(url) <= {"alembic_version"}
    migrate(url)
    assert _diff(url) == []
