"""The in-process worker, the process pool in --once mode and the CLI parser."""

from __future__ import annotations

import signal

import pytest

from app.cli import build_parser
from tests.worker.conftest import wait_until
from tests.worker.sample_tasks import SAMPLE_TASKS
from worker.inprocess import start_in_process_worker
from worker.pool import run_workers


def test_in_process_worker_runs_jobs_and_stops(
    session_factory, wsettings, registry, enqueue, load_job
):
    job_id = enqueue("test.record", {"n": 7})
    background = start_in_process_worker(session_factory, wsettings, tasks=registry)
    try:
        wait_until(lambda: load_job(job_id).status == "succeeded", 15, "the in-process worker")
        assert background.is_alive()
    finally:
        background.stop(timeout=10)
    assert not background.is_alive()
    assert load_job(job_id).result == {"n": 7}


def test_run_workers_once_drains_and_restores_signal_handlers(wsettings, enqueue, load_job):
    ids = [enqueue("test.record", {"n": i}) for i in range(3)]
    before = signal.getsignal(signal.SIGTERM)
    assert run_workers(wsettings, concurrency=1, once=True, tasks=SAMPLE_TASKS) == 0
    assert [load_job(i).status for i in ids] == ["succeeded"] * 3
    assert signal.getsignal(signal.SIGTERM) is before


def test_cli_worker_command_is_registered():
    args = build_parser().parse_args(["worker", "--concurrency", "3", "--once"])
    assert (args.command, args.concurrency, args.once) == ("worker", 3, True)
    assert callable(args.func)


def test_run_workers_refuses_an_unmigrated_database(tmp_path):
    from app.settings import Settings

    settings = Settings(database_url=f"sqlite:///{tmp_path / 'empty.db'}", seed_demo=False)
    with pytest.raises(ValueError, match="lacks the tables jobs, scheduler_ticks, worker_heart"):
        run_workers(settings, concurrency=1, once=True)
