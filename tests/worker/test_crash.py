"""Worker processes: SIGKILL mid-job, graceful SIGTERM, and 4 workers draining 200 jobs."""

from __future__ import annotations

import multiprocessing
import os
import signal
import threading
from collections import Counter

import pytest
import sqlalchemy as sa

from app.tables.jobs import Job
from tests.worker.conftest import wait_until
from tests.worker.sample_tasks import SAMPLE_TASKS, TASK_MARKS, TASK_RUNS
from worker.loop import Worker
from worker.pool import run_worker_process, settings_values

SPAWN = multiprocessing.get_context("spawn")
START_TIMEOUT_S = 60  # a spawned interpreter imports the app; the test machine may be busy


def start_worker_process(settings, worker_id: str, **kw) -> multiprocessing.Process:
    proc = SPAWN.Process(
        target=run_worker_process,
        args=(settings.resolved_database_url, settings_values(settings)),
        kwargs={"tasks": SAMPLE_TASKS, "worker_id": worker_id, "with_scheduler": False, **kw},
        daemon=True,
    )
    proc.start()
    return proc


def runs_of(engine: sa.Engine, job_id: int) -> list[tuple[str, int]]:
    with engine.connect() as conn:
        rows = conn.execute(
            sa.select(TASK_RUNS.c.worker_id, TASK_RUNS.c.attempt)
            .where(TASK_RUNS.c.job_id == job_id)
            .order_by(TASK_RUNS.c.id)
        )
        return [(r.worker_id, r.attempt) for r in rows]


@pytest.mark.slow
def test_sigkill_mid_job_then_second_worker_completes_it_once(
    session_factory, wsettings, registry, enqueue, load_job, marks
):
    job_id = enqueue("test.sleep_and_mark", {"sleep_s": 4.0, "key": "crash"})
    victim = start_worker_process(wsettings, "victim")
    try:
        wait_until(lambda: runs_of(marks, job_id), START_TIMEOUT_S, "the victim to start the job")
        job = load_job(job_id)
        assert (job.status, job.worker_id, job.attempts) == ("running", "victim", 1)
        os.kill(victim.pid, signal.SIGKILL)
        victim.join(10)
        assert victim.exitcode == -signal.SIGKILL
    finally:
        if victim.is_alive():
            victim.kill()
            victim.join(5)

    rescuer = Worker(session_factory, wsettings, tasks=registry, worker_id="rescuer")
    thread = threading.Thread(target=rescuer.run_forever)
    thread.start()
    try:
        # lease 1.5 s + sweep + a second 4 s run
        wait_until(lambda: load_job(job_id).status == "succeeded", 30, "the rescue")
    finally:
        rescuer.request_stop()
        thread.join(10)

    job = load_job(job_id)
    assert (job.worker_id, job.attempts, job.result) == ("rescuer", 2, {"key": "crash"})
    assert runs_of(marks, job_id) == [("victim", 1), ("rescuer", 2)]
    with marks.connect() as conn:
        assert conn.execute(sa.select(TASK_MARKS.c.key, TASK_MARKS.c.job_id)).all() == [
            ("crash", job_id)
        ]


@pytest.mark.slow
def test_sigterm_finishes_the_current_job_then_exits(wsettings, enqueue, load_job, marks):
    job_id = enqueue("test.sleep_and_mark", {"sleep_s": 1.5, "key": "term"})
    proc = start_worker_process(wsettings, "graceful", grace_s=30.0)
    try:
        wait_until(lambda: runs_of(marks, job_id), START_TIMEOUT_S, "the job to start")
        os.kill(proc.pid, signal.SIGTERM)
        proc.join(30)
        assert proc.exitcode == 0
    finally:
        if proc.is_alive():
            proc.kill()
            proc.join(5)
    job = load_job(job_id)
    assert (job.status, job.attempts) == ("succeeded", 1)


@pytest.mark.slow
def test_sigterm_after_the_grace_period_releases_the_job(wsettings, enqueue, load_job, marks):
    job_id = enqueue("test.sleep_and_mark", {"sleep_s": 30.0, "key": "release"})
    proc = start_worker_process(wsettings, "impatient", grace_s=0.2)
    try:
        wait_until(lambda: runs_of(marks, job_id), START_TIMEOUT_S, "the job to start")
        os.kill(proc.pid, signal.SIGTERM)
        proc.join(30)
        assert proc.exitcode == 0
    finally:
        if proc.is_alive():
            proc.kill()
            proc.join(5)
    job = load_job(job_id)
    # back in the queue, and the released attempt does not count
    assert (job.status, job.attempts, job.worker_id) == ("queued", 0, None)
    assert "released by impatient" in job.message


@pytest.mark.slow
@pytest.mark.postgres
@pytest.mark.parametrize("db_url", ["postgres"], indirect=True)
def test_four_worker_processes_drain_200_jobs_exactly_once(session_factory, wsettings, marks):
    with session_factory() as s:
        s.execute(
            sa.insert(Job),
            [
                {
                    "kind": "test.record",
                    "payload": {"n": i},
                    "status": "queued",
                    "priority": i % 3,
                    "max_attempts": 3,
                }
                for i in range(200)
            ],
        )
        s.commit()
    procs = [start_worker_process(wsettings, f"w{i}") for i in range(4)]
    try:

        def done() -> bool:
            with session_factory() as s:
                return s.scalar(sa.select(sa.func.count()).where(Job.status != "succeeded")) == 0

        wait_until(done, 120, "200 jobs to finish")
    finally:
        for p in procs:
            if p.is_alive():
                p.terminate()
        for p in procs:
            p.join(30)
    assert all(p.exitcode == 0 for p in procs)
    with marks.connect() as conn:
        rows = conn.execute(sa.select(TASK_RUNS.c.job_id, TASK_RUNS.c.worker_id)).all()
        jobs = conn.execute(sa.select(Job.id, Job.attempts, Job.worker_id)).all()
    per_job = Counter(r.job_id for r in rows)
    assert len(per_job) == 200 and set(per_job.values()) == {1}
    assert {j.attempts for j in jobs} == {1}
    # each job finished on the worker that ran it
    ran_by = {r.job_id: r.worker_id for r in rows}
    assert all(ran_by[j.id] == j.worker_id for j in jobs)
    assert len({r.worker_id for r in rows}) >= 2


@pytest.mark.slow
def test_python_m_worker_with_two_processes_runs_jobs_and_stops_on_sigterm(
    db_url, session_factory, enqueue, load_job, marks
):
    import subprocess
    import sys

    from app.tables.jobs import WorkerHeartbeat
    from tests.conftest import REPO_ROOT

    ids = [enqueue("jobs.noop", {"echo": i}) for i in range(6)]
    env = {
        **os.environ,
        "MOTIONSTYLE_DATABASE_URL": db_url,
        "MOTIONSTYLE_RETRAIN_INTERVAL_S": "0",
        "MOTIONSTYLE_WORKER_POLL_INTERVAL_S": "0.1",
        "MOTIONSTYLE_HEARTBEAT_INTERVAL_S": "0.25",
    }
    proc = subprocess.Popen(
        [sys.executable, "-m", "worker", "--concurrency", "2"],
        cwd=REPO_ROOT,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    try:

        def two_alive() -> bool:
            with session_factory() as s:
                rows = s.scalars(sa.select(WorkerHeartbeat)).all()
                return len(rows) >= 2

        wait_until(two_alive, START_TIMEOUT_S, "two worker processes")
        wait_until(lambda: all(load_job(i).status == "succeeded" for i in ids), 30, "the jobs")
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)
    assert proc.returncode == 0, err.decode()[-2000:]
    assert [load_job(i).result for i in ids] == [{"echo": i} for i in range(6)]
    with session_factory() as s:
        states = [hb.state for hb in s.scalars(sa.select(WorkerHeartbeat))]
    assert states == ["stopped", "stopped"]
