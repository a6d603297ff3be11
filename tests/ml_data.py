"""Small data and job helpers shared by the ML service and API tests.

The data are a few performers of the generated demo corpus (``app.demo``): 5 fragments per
take, one per action, with machine Effort estimates, so the whole learning pipeline runs on
a tiny, realistic set in well under a second per stage.
"""

from __future__ import annotations

import sqlalchemy as sa
from sqlalchemy.orm import Session, sessionmaker

from app.models import Job
from app.services.demo import seed_demo
from app.settings import Settings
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


def prepare_small(
    session: Session, factory: sessionmaker[Session], settings: Settings, *, blends: int = 30
) -> list[Job]:
    """Seed 4 demo performers and run the demo preparation job: matching, blends, a model."""
    seed_demo(session, n_performers=N_PERFORMERS, blends=blends)
    jobs = run_jobs(factory, settings)
    assert_succeeded(jobs)
    return jobs
