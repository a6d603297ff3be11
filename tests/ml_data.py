"""Small data and job helpers shared by the ML service and API tests.

The data are a few performers of the generated demo corpus (``app.demo``): 5 fragments per
take, one per action, with machine Effort estimates, so the whole learning pipeline runs on
a tiny, realistic set in well under a second per stage.
"""

from __future__ import annotations

import sqlalchemy as sa
from sqlalchemy.orm import Session, sessionmaker

from app.services.demo import seed_demo
from app.settings import Settings
from app.tables import Base, Job
from worker.loop import drain

N_PERFORMERS = 4  # 4 takes x 5 actions = 20 fragments


def seed_small(session: Session, *, n_performers: int = N_PERFORMERS) -> dict:
    """Store a few demo takes with fragments and estimates (no jobs queued)."""
    return seed_demo(session, n_performers=n_performers, enqueue=False)


def run_jobs(
    factory: sessionmaker[Session], settings: Settings, session: Session | None = None
) -> list[Job]:
    """Drain the queue synchronously; return every job, oldest first.

    ``session`` (the test's own) is rolled back and expired, so it sees the jobs' writes.
    """
    drain(factory, settings)
    if session is not None:
        session.rollback()
        session.expire_all()
    with factory() as s:
        return list(s.scalars(sa.select(Job).order_by(Job.id)))


def assert_succeeded(jobs: list[Job]) -> None:
    bad = [(j.id, j.kind, j.status, j.error_type, j.error) for j in jobs if j.status != "succeeded"]
    assert not bad, bad


def count(session: Session, model) -> int:
    session.rollback()
    session.expire_all()
    return int(session.scalar(sa.select(sa.func.count()).select_from(model)) or 0)


ML_TABLES = (
    "skeletons", "takes", "fragments", "content_matches", "jobs", "blends", "labels",
    "trained_models",
)
#: Rows of the ML tables after a real preparation, by database URL and blend count. Later
#: tests restore them instead of recomputing (the tables are emptied after every test).
_PREPARED: dict[tuple[str, int], dict[str, list[dict]]] = {}


def _snapshot(engine: sa.Engine) -> dict[str, list[dict]]:
    tables = Base.metadata.tables
    with engine.connect() as conn:
        # by primary key: rows come back in physical order otherwise, and a parent job
        # updated after its children would be restored after them (a foreign key error)
        return {
            name: [dict(r._mapping) for r in conn.execute(
                tables[name].select().order_by(*tables[name].primary_key.columns)
            )]
            for name in ML_TABLES
        }


def _restore(engine: sa.Engine, snapshot: dict[str, list[dict]]) -> None:
    tables = Base.metadata.tables
    with engine.begin() as conn:
        for name in ML_TABLES:
            if snapshot[name]:
                conn.execute(tables[name].insert(), snapshot[name])
        if conn.dialect.name == "postgresql":  # explicit ids: move the sequences past them
            for name in ML_TABLES:
                conn.execute(sa.text(
                    f"SELECT setval(pg_get_serial_sequence('{name}', 'id'), "
                    f"COALESCE((SELECT MAX(id) FROM {name}), 0) + 1, false)"
                ))


def prepare_small(
    session: Session, factory: sessionmaker[Session], settings: Settings, *, blends: int = 30
) -> list[Job]:
    """4 demo performers after the demo preparation job: matching, blends, a first model.

    The first call per database computes it; later calls restore the stored rows.
    """
    engine = session.get_bind()
    key = (engine.url.render_as_string(hide_password=False), blends)
    if key in _PREPARED:
        _restore(engine, _PREPARED[key])
    else:
        assert all(count(session, Base.metadata.tables[t]) == 0 for t in ML_TABLES)
        seed_demo(session, n_performers=N_PERFORMERS, blends=blends)
        assert_succeeded(run_jobs(factory, settings))
        _PREPARED[key] = _snapshot(engine)
    session.rollback()
    session.expire_all()
    with factory() as s:
        return list(s.scalars(sa.select(Job).order_by(Job.id)))
