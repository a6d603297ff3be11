"""The job module's own rules: typed payloads at enqueue, derived statuses, sequential rounds,
wake-ups, pruning, that no other module issues SQL on the jobs table, and that the values
around it (app/services/job_types.py) carry none."""

from __future__ import annotations

import ast
import re
import threading
from datetime import timedelta
from pathlib import Path

import pytest
import sqlalchemy as sa

from app.errors import InvalidInput
from app.schemas.tasks import TASK_PAYLOADS, TransferPayload
from app.services import jobs
from app.tables import DatasetExport, Evaluation, Job, TrainedModel, Transfer
from app.tables.base import utcnow
from tests.factories import BlendFactory, TakeFactory
from tests.worker.conftest import wait_until
from worker.loop import Worker, drain
from worker.scheduler import RetrainScheduler
from worker.tasks import BUILTIN_TASKS
from worker.wakeup import LocalWakeup, PostgresWakeup, make_wakeup

ROOT = Path(__file__).resolve().parents[2]

# --------------------------------------------------------------------------- payloads


@pytest.mark.parametrize(
    ("payload", "field"),
    [
        ({"transfer_id": "seven", "model_id": 1}, "transfer_id"),
        ({"model_id": 1}, "transfer_id"),
        ({"transfer_id": 1, "model_id": 1, "clip": True}, "clip"),
    ],
)
def test_a_bad_payload_is_refused_at_enqueue_and_nothing_is_written(
    session_factory, marks, payload, field
):
    with session_factory() as s:
        with pytest.raises(InvalidInput, match=f"bad payload for task transfers.run: {field}"):
            jobs.enqueue_job(s, "transfers.run", payload)
        s.rollback()
        assert s.scalar(sa.select(sa.func.count()).select_from(Job)) == 0


def test_a_payload_model_is_stored_as_json_without_nones(session_factory, marks):
    with session_factory() as s:
        job = jobs.enqueue_job(s, "transfers.run", TransferPayload(transfer_id=3, model_id=4))
        s.commit()
        assert job.payload == {"transfer_id": 3, "model_id": 4, "clip_to_reach": False}
        job = jobs.enqueue_job(s, "matching.run", {"n_clusters": None})
        assert job.payload == {}
        with pytest.raises(InvalidInput, match="takes a MatchingPayload payload"):
            jobs.enqueue_job(s, "matching.run", TransferPayload(transfer_id=3, model_id=4))


def test_every_builtin_task_has_a_payload_model():
    assert set(BUILTIN_TASKS) == set(TASK_PAYLOADS)


def test_a_stored_payload_that_no_longer_fits_fails_once_without_retry(
    session_factory, wsettings, registry, enqueue, load_job
):
    job_id = enqueue("jobs.noop", {"echo": 1})
    with session_factory() as s:
        s.get(Job, job_id).payload = {"bogus": 1}  # as written by an older version
        s.commit()
    drain(session_factory, wsettings, tasks=registry)
    job = load_job(job_id)
    assert (job.status, job.attempts, job.error_type) == ("failed", 1, "InvalidInput")
    assert "bogus" in job.error


# --------------------------------------------------------------------------- derived status


@pytest.mark.parametrize(
    ("row_status", "job_status", "expected"),
    [
        ("queued", "queued", "queued"),
        ("queued", "running", "running"),
        ("queued", "waiting", "running"),
        ("queued", "failed", "failed"),
        ("running", "cancelled", "cancelled"),
        ("succeeded", "failed", "succeeded"),
        ("queued", None, "queued"),
    ],
)
def test_status_of_a_result_row_follows_its_job(
    session_factory, marks, row_status, job_status, expected
):
    with session_factory() as s:
        job_id = None
        if job_status is not None:
            job = jobs.enqueue_job(s, "jobs.noop", {})
            job.status = job_status
            s.commit()
            job_id = job.id
        assert jobs.status_from_job(s, row_status, job_id) == expected


# --------------------------------------------------------------------------- rounds


def test_sequential_rounds_of_children(session_factory, wsettings, registry, enqueue, load_job):
    parent = enqueue("test.stages", {"xs": [2, 3, 4]})
    drain(session_factory, wsettings, tasks=registry)
    job = load_job(parent)
    assert (job.status, job.result, job.attempts) == ("succeeded", {"ys": [4, 9, 16]}, 1)
    with session_factory() as s:
        children = jobs.list_jobs(s, parent_id=parent).items
    assert sorted(c.payload["x"] for c in children) == [2, 3, 4]


def test_a_second_round_without_asking_is_refused(
    session_factory, wsettings, registry, enqueue, load_job
):
    parent = enqueue("test.sum_squares", {"xs": [1]})
    drain(session_factory, wsettings, tasks=registry, max_jobs=2)  # parent, child
    from worker.context import JobContext

    with session_factory() as s:
        claimed = jobs.claim_next(s, "w", 30)
        assert claimed is not None and claimed.id == parent
        ctx = JobContext(session=s, settings=wsettings, job=claimed,
                         session_factory=session_factory)
        assert ctx.resumed
        with pytest.raises(InvalidInput, match="one fan-out round per parent"):
            ctx.spawn_children("test.square", [{"x": 2}])


# --------------------------------------------------------------------------- wake-ups


def _enqueue_noop(session_factory, *, commit: bool = True) -> int:
    with session_factory() as s:
        job = jobs.enqueue_job(s, "jobs.noop", {})
        if commit:
            s.commit()
        else:
            s.rollback()
        return job.id


def test_local_wakeup_fires_on_commit_not_on_rollback(session_factory, marks):
    stop = threading.Event()
    wakeup = LocalWakeup(stop, session_factory)
    try:
        _enqueue_noop(session_factory, commit=False)
        assert not wakeup.event.is_set()
        _enqueue_noop(session_factory)
        assert wakeup.event.is_set()
        assert wakeup.wait(30) is True
        assert not wakeup.event.is_set()
    finally:
        wakeup.close()
    _enqueue_noop(session_factory)
    assert not wakeup.event.is_set()  # the hook is gone


def test_postgres_wakeup_fires_when_the_enqueue_commits(session_factory, engine, marks):
    if engine.dialect.name != "postgresql":
        pytest.skip("LISTEN/NOTIFY is PostgreSQL's")
    stop = threading.Event()
    wakeup = make_wakeup(stop, session_factory)
    assert isinstance(wakeup, PostgresWakeup)
    try:
        with session_factory() as s:
            jobs.enqueue_job(s, "jobs.noop", {})
            s.rollback()
        with session_factory() as s:
            jobs.enqueue_job(s, "jobs.noop", {})
            jobs.enqueue_job(s, "jobs.noop", {})
            s.commit()
        assert wakeup.wait(30) is True
        # both notifications were consumed by that wait, the rolled-back one never came
        stop.set()
        assert wakeup.wait(30) is False
    finally:
        wakeup.close()


@pytest.mark.parametrize("in_process", [False, True])
def test_an_idle_worker_starts_a_new_job_long_before_its_poll_interval(
    session_factory, engine, wsettings, registry, load_job, marks, in_process
):
    if engine.dialect.name != "postgresql" and not in_process:
        pytest.skip("a separate worker on SQLite polls")
    settings = wsettings.model_copy(update={"worker_poll_interval_s": 120.0})
    worker = Worker(session_factory, settings, tasks=registry, in_process=in_process)
    thread = threading.Thread(target=worker.run_forever)
    thread.start()
    try:
        wait_until(lambda: worker._wakeup is not None, 30, "the worker to go idle")
        job_id = _enqueue_noop(session_factory)
        wait_until(lambda: load_job(job_id).status == "succeeded", 30, "the job to run")
    finally:
        worker.request_stop()
        thread.join(30)
    assert not thread.is_alive()


# --------------------------------------------------------------------------- pruning


def _finished(s, *, age: timedelta, status: str = "succeeded", parent_id: int | None = None):
    job = jobs.enqueue_job(s, "jobs.noop", {}, parent_id=parent_id)
    job.status, job.finished_at = status, utcnow() - age
    s.flush()
    return job


OLD = timedelta(days=30)


def test_pruning_keeps_recent_active_and_referenced_jobs(session_factory, session, marks):
    s = session
    old = [_finished(s, age=OLD, status=st) for st in ("succeeded", "failed", "cancelled")]
    recent = _finished(s, age=timedelta(hours=1))
    active = jobs.enqueue_job(s, "jobs.noop", {})
    take = TakeFactory()
    refs = {}
    for name, make in {
        "transfer": lambda j: Transfer(input_take_id=take.id, status="succeeded", job_id=j),
        "evaluation": lambda j: Evaluation(settings={}, status="succeeded", job_id=j),
        "export": lambda j: DatasetExport(job_id=j, data=b"zip", counts={}),
        "model": lambda j: TrainedModel(kind="krr", artifact=b"", job_id=j),
    }.items():
        job = _finished(s, age=OLD)
        s.add(make(job.id))
        refs[name] = job.id
    maker = _finished(s, age=OLD)
    blend = BlendFactory(created_by_job_id=maker.id)
    s.commit()
    kept = {recent.id, active.id, *refs.values()}
    blend_id = blend.id

    deleted = jobs.prune_finished_jobs(session_factory, older_than=utcnow() - timedelta(days=7))
    assert deleted == len(old) + 1
    s.expire_all()
    assert set(s.scalars(sa.select(Job.id))) == kept
    assert s.get(type(blend), blend_id).created_by_job_id is None  # the blend stays


def test_pruning_goes_children_first_in_batches_and_waits_for_the_parent(
    session_factory, session, marks
):
    s = session
    parent = _finished(s, age=OLD)
    kids = [_finished(s, age=OLD, parent_id=parent.id) for _ in range(5)]
    running = jobs.enqueue_job(s, "jobs.noop", {})
    running.status = "waiting"
    orphan = _finished(s, age=OLD, parent_id=None)
    child_of_waiting = _finished(s, age=OLD, parent_id=running.id)
    s.commit()
    kept = {running.id, child_of_waiting.id}
    assert len(kids) == 5 and orphan.id != parent.id
    deleted = jobs.prune_finished_jobs(
        session_factory, older_than=utcnow() - timedelta(days=7), batch_size=2
    )
    assert deleted == 7  # 5 children, their parent, the orphan
    s.expire_all()
    assert set(s.scalars(sa.select(Job.id))) == kept


def test_every_foreign_key_to_jobs_is_a_decision():
    keep, provenance, inputs = jobs._job_references()
    assert {f"{c.table.name}.{c.name}" for c in keep} == {
        "transfers.job_id",
        "evaluations.job_id",
        "dataset_exports.job_id",
        "trained_models.job_id",
    }
    assert {f"{c.table.name}.{c.name}" for c in provenance} == {"blends.created_by_job_id"}
    assert {f"{c.table.name}.{c.name}" for c in inputs} == {"job_uploads.job_id"}


def test_the_scheduler_prunes_with_the_retention_setting(session_factory, session, wsettings,
                                                        marks):
    s = session
    _finished(s, age=timedelta(hours=2))
    young = _finished(s, age=timedelta(minutes=10))
    s.commit()
    young_id = young.id
    settings = wsettings.model_copy(update={"job_retention_s": 3600.0})
    RetrainScheduler(session_factory, settings, min_interval_s=0).tick()
    s.expire_all()
    assert set(s.scalars(sa.select(Job.id))) == {young_id}
    off = wsettings.model_copy(update={"job_retention_s": 0.0})
    _finished(s, age=OLD)
    s.commit()
    RetrainScheduler(session_factory, off, min_interval_s=0).tick()
    assert s.scalar(sa.select(sa.func.count()).select_from(Job)) == 2


# --------------------------------------------------------------------------- one module


def test_no_module_but_the_job_module_issues_sql_on_the_jobs_table():
    """Statements on ``jobs`` (Core or ORM) appear only in app/services/jobs.py."""
    pattern = re.compile(
        r"Job\.__table__|\b(select|update|delete|insert)\(\s*Job\b|session\.get\(\s*Job\b"
        r"|select_from\(\s*Job\b|\(Job\.[a-z_]+[,)]"
    )
    offenders = []
    for top in ("app", "worker"):
        for path in sorted((ROOT / top).rglob("*.py")):
            rel = path.relative_to(ROOT).as_posix()
            if rel in ("app/services/jobs.py",) or rel.startswith("app/tables/"):
                continue
            for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
                if pattern.search(line):
                    offenders.append(f"{rel}:{n}: {line.strip()}")
    assert offenders == []


def test_the_job_types_module_holds_no_sql():
    """app/services/job_types.py is what tasks and the worker pass around the job module's
    statements: from SQLAlchemy it takes the Session type only, it names no table model, and
    it runs nothing on a session."""
    path = ROOT / "app" / "services" / "job_types.py"
    text = path.read_text(encoding="utf-8")
    imported = []
    for node in ast.walk(ast.parse(text, str(path))):
        if isinstance(node, ast.ImportFrom) and node.module:
            imported += [f"{node.module}.{a.name}" for a in node.names]
        elif isinstance(node, ast.Import):
            imported += [a.name for a in node.names]
    touching_db = [
        name for name in imported
        if name.split(".")[0] == "sqlalchemy" or name.startswith("app.tables")
    ]
    assert touching_db == ["sqlalchemy.orm.Session"]
    assert re.findall(r"\.(execute|scalars?|add|delete|flush|commit)\(", text) == []


def test_services_do_not_import_the_worker():
    """worker -> services, never back: services see the TaskContext protocol only."""
    offenders = [
        f"{path.relative_to(ROOT).as_posix()}:{n}"
        for path in sorted((ROOT / "app" / "services").rglob("*.py"))
        for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1)
        if re.match(r"\s*(from|import) worker\b", line)
    ]
    assert offenders == []


#: What the worker may import from ``app``: the services, the task payload models it validates,
#: the engine it connects with, the settings, the errors and the clock (``models.base.utcnow``).
WORKER_MAY_IMPORT = (
    "app.services", "app.schemas.tasks", "app.db", "app.settings", "app.errors",
    "app.tables.base",
)


def test_the_worker_reaches_the_database_only_through_services():
    """worker -> services: no table model, route or core module is imported by the worker
    (type-only imports under TYPE_CHECKING aside), so every statement it causes is a
    service's."""
    offenders = []
    for path in sorted((ROOT / "worker").rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
        type_only = {
            id(n) for node in ast.walk(tree)
            if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test)
            for n in ast.walk(node)
        }
        for node in ast.walk(tree):
            if id(node) in type_only:
                continue
            if isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            else:
                continue
            for name in names:
                if name.split(".")[0] == "app" and not any(
                    name == allowed or name.startswith(allowed + ".")
                    for allowed in WORKER_MAY_IMPORT
                ):
                    offenders.append(f"{path.relative_to(ROOT).as_posix()}:{node.lineno} {name}")
    assert offenders == []


def test_demo_preparation_runs_its_stages_as_child_jobs_in_order(
    session_factory, session, wsettings
):
    from app.services.demo import seed_demo

    seeded = seed_demo(session, n_performers=4, blends=8)
    drain(session_factory, wsettings)
    with session_factory() as s:
        parent = s.get(Job, seeded["job_id"])
        children = jobs.list_jobs(s, parent_id=parent.id).items
    assert (parent.status, parent.attempts) == ("succeeded", 1)
    assert [c.kind for c in sorted(children, key=lambda c: c.id)] == [
        "matching.run", "blends.generate", "models.train",
    ]
    assert {c.status for c in children} == {"succeeded"}
    assert set(parent.result) == {"clusters", "blends", "flagged", "model_id", "cv_scores"}
    assert parent.result["blends"] == 8
    train = max(children, key=lambda c: c.id)
    with session_factory() as s:
        assert s.get(TrainedModel, parent.result["model_id"]).job_id == train.id
