"""Fixtures of the worker tests: fast worker settings, the sample tasks and their tables."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest
import sqlalchemy as sa
from sqlalchemy.orm import Session, sessionmaker

from app.services.jobs import enqueue_job
from app.settings import Settings
from app.tables.jobs import Job
from tests.worker.sample_tasks import META, SAMPLE_TASKS
from worker.tasks import TaskRegistry


@pytest.fixture
def marks(db, engine: sa.Engine) -> Iterator[sa.Engine]:
    """The sample tasks' own tables (created for the test, dropped after it); the engine."""
    META.drop_all(engine)
    META.create_all(engine)
    yield engine
    META.drop_all(engine)


@pytest.fixture
def wsettings(db_url: str, tmp_path) -> Settings:
    """Short leases and heartbeats, no retry delay, no schedules."""
    return Settings(
        database_url=db_url,
        environment="test",
        var_dir=tmp_path / "var",
        in_process_worker=False,
        seed_demo=False,
        worker_poll_interval_s=0.05,
        lease_s=1.5,
        heartbeat_interval_s=0.25,
        max_attempts=3,
        retry_backoff_s=0.0,
        retrain_interval_s=0,
        retrain_every_n_labels=0,
    )


@pytest.fixture
def registry() -> TaskRegistry:
    return TaskRegistry(SAMPLE_TASKS)


@pytest.fixture
def enqueue(session_factory: sessionmaker[Session], marks) -> Callable[..., int]:
    """Enqueue and commit one job; returns its id."""

    def _enqueue(kind: str, payload: dict[str, Any] | None = None, **kw: Any) -> int:
        with session_factory() as s:
            job = enqueue_job(s, kind, payload or {}, **kw)
            s.commit()
            return job.id

    return _enqueue


@pytest.fixture
def load_job(session_factory: sessionmaker[Session]) -> Callable[[int], Job]:
    def _load(job_id: int) -> Job:
        with session_factory() as s:
            job = s.get(Job, job_id)
            assert job is not None
            s.expunge(job)
            return job

    return _load


def wait_until(predicate: Callable[[], Any], timeout_s: float, what: str) -> Any:
    """Poll ``predicate`` every 50 ms until it is truthy; fail the test after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.05)
    pytest.fail(f"timed out after {timeout_s} s waiting for {what}")
