"""Migrations: empty -> head -> one step down -> head on both databases; the models match."""

from __future__ import annotations

from datetime import UTC, datetime

import numpy as np
import pytest
import sqlalchemy as sa
from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext
from alembic.script import ScriptDirectory

from app.db import build_engine
from app.migrate import alembic_config, current_revision, downgrade, migrate
from app.tables import Base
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


def test_0004_replaces_stale_estimates_by_a_recompute_job(empty_db_url, tmp_path):
    """Estimates stored before 0004 are deleted at upgrade, a recompute job is queued, and
    the worker stores estimates from the current descriptors for every item it can."""
    from app.db import build_session_factory
    from app.services.estimates import RECOMPUTE_TASK, estimate_items
    from app.settings import Settings
    from app.tables import Job, Label, item_key
    from tests import factories
    from worker.loop import drain

    url = empty_db_url
    migrate(url, "0003")
    engine = build_engine(url)
    make_session = build_session_factory(engine)
    stale = {"flow": 3.0, "weight": -3.0, "time": 3.0}
    try:
        with make_session() as s:
            factories.bind(s)
            try:
                frag = factories.FragmentFactory(take=factories.TakeFactory(frames=40))
                blend = factories.BlendFactory(fragment_i=frag)
                short = factories.FragmentFactory(take=factories.TakeFactory(frames=3))
            finally:
                factories.bind(None)
            items = [("fragment", frag.id), ("fragment", blend.fragment_j_id),
                     ("blend", blend.id), ("fragment", short.id)]
            # the labels table as 0003 left it: plain SQL, not today's model
            for kind, number in items:
                s.execute(sa.text(
                    "INSERT INTO labels (fragment_id, blend_id, item_key, flow, weight, time, "
                    "source, is_repeat, created_at, updated_at) VALUES (:f, :b, :key, :flow, "
                    ":weight, :time, 'estimate', :no, :now, :now)"
                ), {"f": number if kind == "fragment" else None,
                    "b": number if kind == "blend" else None, "key": item_key(kind, number),
                    "no": False, "now": datetime.now(UTC), **stale})
            s.commit()
        migrate(url)
        with make_session() as s:
            assert s.scalar(sa.select(sa.func.count()).where(Label.source == "estimate")) == 0
            job = s.scalars(sa.select(Job)).one()
            assert (job.kind, job.status, job.idempotency_key) == (
                RECOMPUTE_TASK, "queued", "estimates.recompute:0004"
            )
        settings = Settings(database_url=url, environment="test", var_dir=tmp_path / "var",
                            in_process_worker=False, seed_demo=False)
        assert drain(make_session, settings) == 1
        with make_session() as s:
            job = s.scalars(sa.select(Job)).one()
            assert job.status == "succeeded", job.error
            assert job.result["estimated"] == 3 and job.result["without_descriptors"] == 1
            rows = {
                lab.item_key: (lab.flow, lab.weight, lab.time)
                for lab in s.scalars(sa.select(Label).where(Label.source == "estimate"))
            }
            keys = [item_key(kind, number) for kind, number in items]
            assert set(rows) == set(keys[:3])  # the 3-frame fragment has no descriptors
            np.testing.assert_allclose([rows[k] for k in keys[:3]], estimate_items(s, items[:3]))
            assert rows[keys[0]] != tuple(stale.values())
        downgrade(url, "0003")  # drops the job row; upgrading again queues a fresh one
        migrate(url)
        with make_session() as s:
            assert s.scalars(sa.select(Job.status)).all() == ["queued"]
    finally:
        engine.dispose()


def test_0004_queues_nothing_on_an_empty_database(empty_db_url):
    migrate(empty_db_url)
    engine = build_engine(empty_db_url)
    try:
        with engine.connect() as conn:
            assert conn.execute(sa.text("SELECT COUNT(*) FROM jobs")).scalar() == 0
    finally:
        engine.dispose()


def test_0006_moves_tokens_to_api_tokens_and_back(empty_db_url):
    """A token issued before 0006 (unkeyed SHA-256 in users.token_hash) still logs in after
    the upgrade, is re-hashed with the server secret on first use, and a downgrade restores
    the hash of a token not yet re-hashed."""
    import hashlib

    from app.db import build_session_factory
    from app.services.auth import authenticate_token, keyed_hash

    url = empty_db_url
    migrate(url, "0005")
    old = {"ada": "token-of-ada", "bo": "token-of-bo"}
    engine = build_engine(url)
    try:
        with engine.begin() as conn:
            for name, token in old.items():
                conn.execute(
                    sa.text(
                        "INSERT INTO users (name, role, token_hash, created_at) "
                        "VALUES (:n, 'expert', :h, :t)"
                    ),
                    {"n": name, "h": hashlib.sha256(token.encode()).hexdigest(),
                     "t": datetime(2026, 1, 1, tzinfo=UTC)},
                )
        migrate(url)
        with build_session_factory(engine)() as s:
            assert authenticate_token(s, old["ada"], secret="k" * 40).name == "ada"
            s.commit()
        with engine.connect() as conn:
            rows = dict(conn.execute(sa.text(
                "SELECT u.name, t.scheme FROM api_tokens t JOIN users u ON u.id = t.user_id"
            )).all())
            assert rows == {"ada": "hmac-sha256", "bo": "sha256"}
            assert conn.execute(sa.text(
                "SELECT count(*) FROM users WHERE token_hash IN (:a, :b)"
            ), {"a": hashlib.sha256(b"token-of-ada").hexdigest(),
                "b": hashlib.sha256(b"token-of-bo").hexdigest()}).scalar() == 0
            ada_hash = conn.execute(sa.text(
                "SELECT token_hash FROM api_tokens WHERE scheme = 'hmac-sha256'"
            )).scalar()
            assert ada_hash == keyed_hash("k" * 40, old["ada"])
        downgrade(url, "0005")
        with engine.connect() as conn:
            bo = conn.execute(sa.text("SELECT token_hash FROM users WHERE name = 'bo'")).scalar()
            assert bo == hashlib.sha256(b"token-of-bo").hexdigest()
    finally:
        engine.dispose()
