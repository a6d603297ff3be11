"""Scheduled retraining: one job per period across workers, only when labels changed."""

from __future__ import annotations

import threading
from datetime import UTC, datetime, timedelta

import pytest
import sqlalchemy as sa

from app.errors import InvalidInput
from app.services.retrain_schedule import labels_changed_since_model
from app.tables.jobs import Job, SchedulerLock
from app.tables.labels import LabelEvent
from tests.factories import BlendFactory, LabelFactory
from tests.worker.conftest import wait_until
from worker.loop import Worker, drain
from worker.scheduler import CronSchedule, RetrainScheduler

T0 = datetime(2026, 12, 13, 8, 0, 0, tzinfo=UTC)


def label_blends(n: int = 6) -> None:
    """Enough labelled blends for the training service to accept a retrain."""
    for i in range(n):
        LabelFactory(blend=BlendFactory(), flow=i / n)


def retrain_jobs(session_factory) -> list[Job]:
    with session_factory() as s:
        jobs = s.scalars(sa.select(Job).where(Job.kind == "models.train").order_by(Job.id)).all()
        for j in jobs:
            s.expunge(j)
        return list(jobs)


def tick_concurrently(session_factory, settings, now: datetime | list[datetime]) -> list:
    """Schedulers (one per worker; 3, or one per time given) tick at once; what each enqueued."""
    nows = now if isinstance(now, list) else [now] * 3
    n = len(nows)
    barrier = threading.Barrier(n)
    results: list = [None] * n

    def run(i: int) -> None:
        sched = RetrainScheduler(session_factory, settings, min_interval_s=0)
        barrier.wait()
        results[i] = sched.tick_schedule(nows[i])

    threads = [threading.Thread(target=run, args=(i,)) for i in range(n)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(30)
    return results


def test_cron_parser_and_matching():
    every10 = CronSchedule.parse("*/10 * * * *")
    day = [T0 + timedelta(minutes=m) for m in range(24 * 60)]
    assert {t.minute for t in day if every10.matches(t)} == set(range(0, 60, 10))
    assert every10.matches(T0.replace(minute=20))
    assert every10.matches(T0.replace(minute=20, second=59))  # the minute matches
    assert not every10.matches(T0.replace(minute=21))
    assert every10.latest_at_or_before(T0.replace(minute=29, second=59)) == T0.replace(minute=20)
    assert every10.latest_at_or_before(T0.replace(minute=20)) == T0.replace(minute=20)
    # the latest match is found however far back it lies
    yearly = CronSchedule.parse("0 0 1 1 *")
    assert yearly.latest_at_or_before(T0) == datetime(2026, 1, 1, tzinfo=UTC)

    nightly = CronSchedule.parse("30 2 * * 1-5")  # 02:30 on weekdays
    monday = datetime(2026, 12, 14, 2, 30, tzinfo=UTC)
    assert nightly.matches(monday)
    assert not nightly.matches(monday - timedelta(days=1))  # Sunday
    assert CronSchedule.parse("0 0 * * 7").matches(datetime(2026, 12, 13, tzinfo=UTC))  # Sunday
    odd_hours = CronSchedule.parse("5,7 1-3/2 * * *")
    assert {(t.hour, t.minute) for t in day if odd_hours.matches(t)} == {
        (1, 5), (1, 7), (3, 5), (3, 7)
    }
    # day and weekday both restricted: either matches, as in cron
    either = CronSchedule.parse("0 0 13 * 1")
    assert either.matches(datetime(2026, 12, 13, tzinfo=UTC))  # the 13th, a Sunday
    assert either.matches(datetime(2026, 12, 14, tzinfo=UTC))  # a Monday
    assert not either.matches(datetime(2026, 12, 15, tzinfo=UTC))
    for bad, what in (
        ("* * * *", "5 fields"),
        ("* * * * * *", "5 fields"),  # croniter's seconds field is not accepted
        ("@daily", "5 fields"),
        ("61 * * * *", "out of range"),
        ("*/0 * * * *", "step"),
        ("a * * * *", "not acceptable"),
        ("0 0 31 2 *", "never matches"),
    ):
        with pytest.raises(InvalidInput, match=what):
            CronSchedule.parse(bad)


def test_period_from_interval_and_cron(session_factory, wsettings):
    sched = RetrainScheduler(
        session_factory, wsettings.model_copy(update={"retrain_interval_s": 600})
    )
    assert sched.period(T0) == sched.period(T0 + timedelta(minutes=9, seconds=59))
    assert sched.period(T0 + timedelta(minutes=10)) == sched.period(T0) + 1
    assert RetrainScheduler(session_factory, wsettings).period(T0) is None  # 0 disables
    cron = RetrainScheduler(
        session_factory, wsettings.model_copy(update={"retrain_cron": "*/10 * * * *"})
    )
    assert cron.period(T0 + timedelta(minutes=7)) == int(T0.timestamp() // 60)


def test_one_retrain_per_period_with_three_workers_and_none_without_changes(
    session, session_factory, wsettings, registry, marks
):
    settings = wsettings.model_copy(update={"retrain_interval_s": 600})
    period = timedelta(minutes=10)

    # no labels yet: the period is claimed, nothing is enqueued
    assert tick_concurrently(session_factory, settings, T0) == [None, None, None]
    assert retrain_jobs(session_factory) == []

    label_blends()
    results = tick_concurrently(session_factory, settings, T0 + period)
    assert sum(r is not None for r in results) == 1
    # later ticks in the same period do nothing
    assert (
        tick_concurrently(session_factory, settings, T0 + period + timedelta(minutes=5))
        == [None] * 3
    )
    jobs = retrain_jobs(session_factory)
    assert len(jobs) == 1 and jobs[0].payload == {"kind": "krr"}

    # the retrain runs (a stand-in records the model); the labels are now those of the model
    drain(session_factory, settings, tasks=registry)
    with session_factory() as s:
        assert not labels_changed_since_model(s)
    assert tick_concurrently(session_factory, settings, T0 + 2 * period) == [None] * 3
    assert len(retrain_jobs(session_factory)) == 1

    # a new label: the next period retrains again, once
    LabelFactory(time=2.0)
    results = tick_concurrently(session_factory, settings, T0 + 3 * period)
    assert sum(r is not None for r in results) == 1
    assert len(retrain_jobs(session_factory)) == 2

    with session_factory() as s:
        locks = s.scalars(sa.select(SchedulerLock).order_by(SchedulerLock.period)).all()
        assert [lock.job_id is not None for lock in locks] == [False, True, False, True]
        assert len({lock.period for lock in locks}) == 4


def test_no_second_retrain_while_one_is_queued(session, session_factory, wsettings, marks):
    settings = wsettings.model_copy(update={"retrain_interval_s": 600})
    label_blends()
    sched = RetrainScheduler(session_factory, settings, min_interval_s=0)
    assert sched.tick_schedule(T0) is not None
    assert sched.tick_schedule(T0 + timedelta(minutes=10)) is None  # first one still queued
    assert len(retrain_jobs(session_factory)) == 1


def test_retrain_after_every_n_new_labels(session, session_factory, wsettings):
    settings = wsettings.model_copy(update={"retrain_every_n_labels": 2})
    label_blends()
    sched = RetrainScheduler(session_factory, settings, min_interval_s=0)

    def submit(n: int) -> None:
        with session_factory() as s:
            for i in range(n):
                s.add(LabelEvent(item_key=f"f:{i}", kind="submit", flow=0, weight=0, time=0))
            s.commit()

    submit(1)
    assert sched.tick_label_count() is None
    submit(4)  # 5 submissions: bucket 2
    job = sched.tick_label_count()
    assert job is not None and job.idempotency_key == "models.train:None:labels:2"
    assert sched.tick_label_count() is None
    submit(1)  # 6: bucket 3
    assert sched.tick_label_count().idempotency_key == "models.train:None:labels:3"
    assert len(retrain_jobs(session_factory)) == 2


@pytest.mark.slow
def test_three_running_workers_enqueue_one_retrain_per_period(
    session, session_factory, wsettings, registry, marks
):
    """Real workers with the schedule every second: never two retrains in one period."""
    settings = wsettings.model_copy(update={"retrain_interval_s": 1.0})
    label_blends()
    workers = [
        Worker(
            session_factory,
            settings,
            tasks=registry,
            scheduler=RetrainScheduler(session_factory, settings, min_interval_s=0.02),
        )
        for _ in range(3)
    ]
    threads = [threading.Thread(target=w.run_forever) for w in workers]
    for t in threads:
        t.start()
    try:
        wait_until(
            lambda: any(j.status == "succeeded" for j in retrain_jobs(session_factory)),
            20,
            "the first retrain",
        )
        # labels are unchanged now: a few more periods pass without a retrain
        n_locks_before = _count(session_factory, SchedulerLock)
        wait_until(
            lambda: _count(session_factory, SchedulerLock) >= n_locks_before + 2,
            20,
            "two more schedule periods",
        )
    finally:
        for w in workers:
            w.request_stop()
        for t in threads:
            t.join(10)
    jobs = retrain_jobs(session_factory)
    assert len(jobs) == 1
    with session_factory() as s:
        locks = s.scalars(sa.select(SchedulerLock)).all()
    assert sum(lock.job_id is not None for lock in locks) == 1


def _count(session_factory, model) -> int:
    with session_factory() as s:
        return s.scalar(sa.select(sa.func.count()).select_from(model))


def test_adjacent_periods_ticking_together_enqueue_one_retrain(session, session_factory, wsettings):
    """A slow tick of period p and a tick of p + 1 at the same moment: one job, not two."""
    settings = wsettings.model_copy(update={"retrain_interval_s": 600})
    label_blends()
    for round_ in range(3):
        base = T0 + timedelta(hours=round_)
        results = tick_concurrently(session_factory, settings, [base, base + timedelta(minutes=10)])
        assert sum(r is not None for r in results) == 1, round_
        with session_factory() as s:
            s.execute(sa.delete(Job))
            s.commit()
