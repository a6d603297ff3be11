"""The worker loop in drain mode and in a thread, on SQLite and PostgreSQL."""

from __future__ import annotations

import threading
import time
from datetime import UTC, timedelta

import pytest
import sqlalchemy as sa

from app.errors import Conflict, NotFound
from app.services.jobs import (
    cancel_job,
    claim_next,
    enqueue_job,
    get_job,
    list_jobs,
    sweep_expired_leases,
)
from app.tables.base import utcnow
from app.tables.jobs import Job, WorkerHeartbeat
from tests.worker.conftest import wait_until
from tests.worker.sample_tasks import TASK_MARKS, TASK_RUNS
from worker.loop import Worker, drain
from worker.retry import RetryPolicy
from worker.tasks import TaskRegistry, UnknownTask


def runs(engine: sa.Engine) -> list[tuple[int, str, int]]:
    with engine.connect() as conn:
        return [
            (r.job_id, r.worker_id, r.attempt)
            for r in conn.execute(sa.select(TASK_RUNS).order_by(TASK_RUNS.c.id))
        ]


def marks_of(engine: sa.Engine) -> list[tuple[str, int]]:
    with engine.connect() as conn:
        return [(r.key, r.job_id) for r in conn.execute(sa.select(TASK_MARKS))]


def test_drain_runs_jobs_in_priority_then_fifo_order(
    session_factory, wsettings, registry, enqueue, load_job, marks
):
    low = enqueue("test.record", {"n": 1}, priority=0)
    high = enqueue("test.record", {"n": 2}, priority=10)
    low2 = enqueue("test.record", {"n": 3}, priority=0)
    mid = enqueue("test.record", {"n": 4}, priority=5)

    assert drain(session_factory, wsettings, tasks=registry) == 4

    assert [r[0] for r in runs(marks)] == [high, mid, low, low2]
    for job_id, n in ((low, 1), (high, 2), (low2, 3), (mid, 4)):
        job = load_job(job_id)
        assert (job.status, job.result, job.attempts, job.progress) == (
            "succeeded",
            {"n": n},
            1,
            1.0,
        )
        assert job.finished_at is not None and job.worker_id is not None
    # the queue is empty: a second drain does nothing
    assert drain(session_factory, wsettings, tasks=registry) == 0


def test_drain_max_jobs_and_future_jobs(session_factory, wsettings, registry, enqueue, load_job):
    a = enqueue("test.record")
    b = enqueue("test.record")
    later = enqueue("test.record", scheduled_at=utcnow() + timedelta(hours=1))
    assert drain(session_factory, wsettings, tasks=registry, max_jobs=1) == 1
    assert load_job(a).status == "succeeded"
    assert load_job(b).status == "queued"
    assert drain(session_factory, wsettings, tasks=registry) == 1
    assert load_job(later).status == "queued"


def test_failing_handler_is_retried_then_failed_with_its_message(
    session_factory, wsettings, registry, enqueue, load_job, marks
):
    job_id = enqueue("test.fail", {"message": "disk on fire"}, max_attempts=3)

    assert drain(session_factory, wsettings, tasks=registry) == 3

    job = load_job(job_id)
    assert job.status == "failed"
    assert job.attempts == 3
    assert job.error_type == "RuntimeError"
    assert job.error == "disk on fire"
    assert job.result is None
    assert job.finished_at is not None
    assert [r[2] for r in runs(marks)] == [1, 2, 3]
    # the task's writes of failed attempts were rolled back
    assert marks_of(marks) == []


def test_retry_succeeds_on_second_attempt(session_factory, wsettings, registry, enqueue, load_job):
    job_id = enqueue("test.fail_once")
    assert drain(session_factory, wsettings, tasks=registry) == 2
    job = load_job(job_id)
    assert (job.status, job.attempts, job.result) == ("succeeded", 2, {"attempt": 2})
    # the message of the failed attempt is not left on a succeeded job
    assert job.error is None and job.error_type is None


def test_retry_backoff_schedules_the_next_attempt_later(
    session_factory, wsettings, registry, enqueue, load_job
):
    settings = wsettings.model_copy(update={"retry_backoff_s": 60.0})
    job_id = enqueue("test.fail", {"message": "later"})
    before = utcnow()

    assert drain(session_factory, settings, tasks=registry) == 1

    job = load_job(job_id)
    assert job.status == "queued"
    assert job.attempts == 1
    assert job.error == "later"
    scheduled = job.scheduled_at.replace(tzinfo=job.scheduled_at.tzinfo or UTC)
    assert scheduled >= before + timedelta(seconds=59)


def test_retry_policy_backoff_and_limits():
    policy = RetryPolicy(max_attempts=4, backoff_s=2.0, max_backoff_s=5.0)
    now = utcnow()
    assert policy.next_attempt_at(1, now) == now + timedelta(seconds=2)
    assert policy.next_attempt_at(2, now) == now + timedelta(seconds=4)
    assert policy.next_attempt_at(3, now) == now + timedelta(seconds=5)  # capped
    assert policy.next_attempt_at(4, now) is None
    assert policy.next_attempt_at(1, now, NotFound("gone")) is None  # not retryable
    assert policy.next_attempt_at(1, now, max_attempts=1) is None
    with pytest.raises(ValueError, match="max_attempts"):
        RetryPolicy(max_attempts=0)


def test_unknown_task_fails_that_job_only(session_factory, wsettings, registry, enqueue, load_job):
    bad = enqueue("nosuch.task")
    good = enqueue("test.record")
    missing_module = TaskRegistry({"test.missing": "no_such_module_xyz:run"})

    assert drain(session_factory, wsettings, tasks=registry) == 2

    job = load_job(bad)
    assert (job.status, job.attempts, job.error_type) == ("failed", 1, "UnknownTask")
    assert "unknown task 'nosuch.task'" in job.error
    assert load_job(good).status == "succeeded"
    with pytest.raises(UnknownTask, match="cannot import no_such_module_xyz"):
        missing_module.resolve("test.missing")


def test_task_returning_a_non_dict_fails(session_factory, wsettings, registry, enqueue, load_job):
    job_id = enqueue("test.bad_result", max_attempts=1)
    drain(session_factory, wsettings, tasks=registry)
    job = load_job(job_id)
    assert (job.status, job.error_type) == ("failed", "TypeError")
    assert "returned list, expected a dict" in job.error


def test_progress_after_a_task_write_does_not_stall(
    session_factory, wsettings, registry, enqueue, load_job, marks
):
    """On SQLite the task's write lock blocks other writers; progress is skipped, not waited."""
    job_id = enqueue("test.write_then_progress")
    t0 = time.perf_counter()
    drain(session_factory, wsettings, tasks=registry)
    assert time.perf_counter() - t0 < 4.0
    job = load_job(job_id)
    assert job.status == "succeeded" and job.message == "step 4"
    expected = [False] * 5 if marks.dialect.name == "sqlite" else [True] * 5
    assert job.result == {"written": expected}
    assert marks_of(marks) == [("written", job_id)]


def test_enqueue_idempotency_key_returns_the_same_job(session_factory, marks):
    with session_factory() as s:
        first = enqueue_job(s, "test.record", {"n": 1}, idempotency_key="abc")
        again = enqueue_job(s, "test.record", {"n": 2}, idempotency_key="abc")
        s.commit()
        assert first.id == again.id
        items, total, _ = list_jobs(s)
        assert total == 1 and items[0].payload == {"n": 1}
        with pytest.raises(NotFound, match="job 999999 not found"):
            get_job(s, 999999)


def test_list_jobs_filters_and_pages(session_factory, marks):
    with session_factory() as s:
        ids = [enqueue_job(s, "test.record", {}, created_by_id=i % 2).id for i in range(5)]
        enqueue_job(s, "test.fail", {})
        s.commit()
        items, total, _ = list_jobs(s, kind="test.record", created_by_id=0, limit=2)
        assert total == 3
        assert [j.id for j in items] == [ids[4], ids[2]]
        items, total, _ = list_jobs(s, kind="test.record", created_by_id=0, limit=2, offset=2)
        assert [j.id for j in items] == [ids[0]]
        assert list_jobs(s, status="failed")[1] == 0


def test_the_job_count_stops_at_its_limit_and_says_so(session_factory, marks, monkeypatch):
    from app.services import jobs

    monkeypatch.setattr(jobs, "JOB_COUNT_LIMIT", 3)
    with session_factory() as s:
        ids = [enqueue_job(s, "test.record", {}, created_by_id=7).id for _ in range(4)]
        s.commit()
        page = list_jobs(s, created_by_id=7, limit=2)
        assert (page.total, page.total_exact) == (3, False)
        assert [j.id for j in page.items] == [ids[3], ids[2]]  # the page itself is whole
        page = list_jobs(s, created_by_id=7, limit=10, offset=1)
        assert [j.id for j in page.items] == ids[2::-1]
        s.delete(s.get(jobs.Job, ids[0]))
        s.commit()
        page = list_jobs(s, created_by_id=7)
        assert (page.total, page.total_exact) == (3, True)


def test_cancel_queued_job(session_factory, wsettings, registry, enqueue, load_job, marks):
    job_id = enqueue("test.record")
    with session_factory() as s:
        job = cancel_job(s, job_id)
        assert job.status == "cancelled"
        with pytest.raises(Conflict, match="already finished"):
            cancel_job(s, job_id)
    assert drain(session_factory, wsettings, tasks=registry) == 0
    assert runs(marks) == []
    assert load_job(job_id).finished_at is not None


def test_cancel_running_job_discards_its_result(
    session_factory, wsettings, registry, enqueue, load_job, marks
):
    job_id = enqueue("test.sleep_and_mark", {"sleep_s": 30, "key": "k"})
    worker = Worker(session_factory, wsettings, tasks=registry)
    thread = threading.Thread(target=worker.run_forever)
    thread.start()
    try:
        # progress is visible from another session while the job runs
        wait_until(lambda: load_job(job_id).progress > 0, 10, "progress of the running job")
        running = load_job(job_id)
        assert running.status == "running" and running.worker_id == worker.worker_id
        assert running.message.startswith("slept")
        with session_factory() as s:
            assert cancel_job(s, job_id).cancel_requested
        wait_until(lambda: load_job(job_id).status == "cancelled", 10, "the cancellation")
    finally:
        worker.request_stop()
        thread.join(10)
    job = load_job(job_id)
    assert job.result is None and job.attempts == 1
    assert marks_of(marks) == []


def test_parent_waits_for_children_and_gets_their_results_in_order(
    session_factory, wsettings, registry, enqueue, load_job, marks
):
    parent = enqueue("test.sum_squares", {"xs": [3, 1, 2]}, priority=4)

    # the parent runs, spawns three children and waits
    assert drain(session_factory, wsettings, tasks=registry, max_jobs=1) == 1
    job = load_job(parent)
    assert job.status == "waiting" and job.worker_id is None
    with session_factory() as s:
        children, total, _ = list_jobs(s, parent_id=parent)
        assert total == 3
        assert {c.priority for c in children} == {4}
        assert sorted(c.payload["x"] for c in children) == [1, 2, 3]

    # children run, the parent is resumed and completes
    assert drain(session_factory, wsettings, tasks=registry) == 4
    job = load_job(parent)
    assert job.status == "succeeded"
    assert job.result == {"ys": [9, 1, 4], "sum": 14}
    assert job.attempts == 1  # the resume is not a new attempt
    assert [r[0] for r in runs(marks)].count(parent) == 2


def test_failed_child_fails_the_parent_and_cancels_its_siblings(
    session_factory, wsettings, registry, enqueue, load_job
):
    parent = enqueue("test.sum_squares", {"xs": [1, 2, 3, 4], "fail": [2]})
    drain(session_factory, wsettings, tasks=registry)
    job = load_job(parent)
    assert job.status == "failed"
    assert job.error_type == "ChildFailed"
    assert "failed: RuntimeError: cannot square 2" in job.error
    with session_factory() as s:
        children = list_jobs(s, parent_id=parent).items
        by_x = {c.payload["x"]: c.status for c in children}
    assert by_x[1] == "succeeded" and by_x[2] == "failed"
    assert {by_x[3], by_x[4]} <= {"cancelled"}


def test_cancelling_a_waiting_parent_cancels_children(
    session_factory, wsettings, registry, enqueue, load_job
):
    parent = enqueue("test.sum_squares", {"xs": [1, 2]})
    drain(session_factory, wsettings, tasks=registry, max_jobs=1)
    with session_factory() as s:
        assert cancel_job(s, parent).status == "cancelled"
        children = list_jobs(s, parent_id=parent).items
    assert {c.status for c in children} == {"cancelled"}
    assert drain(session_factory, wsettings, tasks=registry) == 0


def test_expired_lease_is_swept_and_the_old_owner_cannot_complete(
    session_factory, wsettings, registry, enqueue, load_job, marks
):
    job_id = enqueue("test.sleep_and_mark", {"sleep_s": 0, "key": "once"})
    # worker A claims with a lease that is already over, as if it had hung or died
    with session_factory() as s:
        stale = claim_next(s, "worker-A", -1.0)
    assert stale is not None and stale.id == job_id
    assert sweep_expired_leases(session_factory) == 1
    job = load_job(job_id)
    assert (job.status, job.worker_id, job.attempts) == ("queued", None, 1)
    assert "worker-A lost its lease" in job.message

    # worker B takes it over and completes
    assert drain(session_factory, wsettings, tasks=registry, worker_id="worker-B") == 1
    assert load_job(job_id).status == "succeeded"

    # A wakes up and finishes its stale attempt: nothing of it is committed
    a = Worker(session_factory, wsettings, tasks=registry, worker_id="worker-A")
    assert a.run_job(stale) == "lost"
    job = load_job(job_id)
    assert (job.status, job.worker_id, job.attempts) == ("succeeded", "worker-B", 2)
    assert marks_of(marks) == [("once", job_id)]


def test_lease_expiry_after_the_last_attempt_fails_the_job(session_factory, enqueue, load_job):
    job_id = enqueue("test.record", max_attempts=1)
    with session_factory() as s:
        assert claim_next(s, "worker-A", -1.0) is not None
    assert sweep_expired_leases(session_factory) == 1
    job = load_job(job_id)
    assert (job.status, job.error_type) == ("failed", "LeaseExpired")
    assert "attempts used up: 1/1" in job.error


def test_worker_heartbeat_row_and_lease_extension(
    session_factory, wsettings, registry, enqueue, load_job
):
    job_id = enqueue("test.sleep_and_mark", {"sleep_s": 2.0, "key": "hb"})
    worker = Worker(session_factory, wsettings, tasks=registry, worker_id="hb-worker")
    thread = threading.Thread(target=worker.run_forever)
    thread.start()
    try:
        wait_until(lambda: load_job(job_id).status == "running", 10, "the job to start")

        def busy_heartbeat():
            with session_factory() as s:
                hb = s.get(WorkerHeartbeat, "hb-worker")
                return hb is not None and hb.state == "busy" and hb.current_job_id == job_id

        wait_until(busy_heartbeat, 5, "a busy heartbeat")
        # the job outlives its 1.5 s lease because the heartbeat extends it
        wait_until(lambda: load_job(job_id).status == "succeeded", 15, "the job to finish")
    finally:
        worker.request_stop()
        thread.join(10)
    job = load_job(job_id)
    assert job.attempts == 1
    with session_factory() as s:
        hb = s.get(WorkerHeartbeat, "hb-worker")
        assert hb.state == "stopped" and hb.current_job_id is None


def test_a_finished_job_and_its_worker_never_disagree(
    session_factory, wsettings, registry, enqueue
):
    """Whoever sees the job succeeded sees its worker free: both change in one commit."""
    job_id = enqueue("test.sleep_and_mark", {"sleep_s": 0.6, "key": "free"})
    worker = Worker(session_factory, wsettings, tasks=registry, worker_id="free-worker")
    thread = threading.Thread(target=worker.run_forever)
    thread.start()

    def snapshot():
        with session_factory() as s:  # one read transaction: the job and the worker row
            job = s.get(Job, job_id)
            hb = s.get(WorkerHeartbeat, "free-worker")
            return job.status, (hb.state, hb.current_job_id) if hb is not None else None

    try:
        status, row = wait_until(
            lambda: (snap := snapshot())[0] == "succeeded" and snap, 15, "the job to finish")
        assert row == ("idle", None)
    finally:
        worker.request_stop()
        thread.join(10)


def test_claim_skips_jobs_that_are_not_queued(session_factory, enqueue):
    job_id = enqueue("test.record")
    with session_factory() as s:
        s.execute(sa.update(Job).where(Job.id == job_id).values(status="waiting"))
        s.commit()
        assert claim_next(s, "w", 10) is None


def test_every_builtin_task_resolves_to_a_function():
    registry = TaskRegistry()
    for name in registry.names():
        assert callable(registry.resolve(name)), name
    assert "transfers.run" in registry.names() and "models.train" in registry.names()


def test_cancel_of_a_task_that_never_checks_discards_its_result_at_completion(
    session_factory, wsettings, registry, enqueue, load_job, marks
):
    job_id = enqueue("test.sleep_unchecked", {"sleep_s": 1.0, "key": "late"})
    worker = Worker(session_factory, wsettings, tasks=registry)
    thread = threading.Thread(target=worker.run_forever)
    thread.start()
    try:
        wait_until(lambda: runs(marks), 10, "the job to start")
        with session_factory() as s:
            cancel_job(s, job_id)
        wait_until(lambda: load_job(job_id).status == "cancelled", 10, "the cancellation")
    finally:
        worker.request_stop()
        thread.join(10)
    assert load_job(job_id).result is None
    assert marks_of(marks) == []


def test_child_lost_for_good_fails_its_waiting_parent(
    session_factory, wsettings, registry, enqueue, load_job
):
    parent = enqueue("test.sum_squares", {"xs": [5]})
    drain(session_factory, wsettings, tasks=registry, max_jobs=1)
    assert load_job(parent).status == "waiting"
    with session_factory() as s:
        child = claim_next(s, "doomed", -1.0)  # children have max_attempts=1
    assert child is not None and child.parent_id == parent
    assert sweep_expired_leases(session_factory) == 1
    assert load_job(child.id).error_type == "LeaseExpired"
    job = load_job(parent)
    assert (job.status, job.error_type) == ("failed", "ChildFailed")
    assert f"child job {child.id} (test.square) failed: LeaseExpired" in job.error
