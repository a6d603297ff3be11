"""Test-only tasks, registered through ``TaskRegistry(extra=SAMPLE_TASKS)``.

They write to two tables of their own metadata (created by the ``marks`` fixture):
``task_runs`` gets a row the moment an attempt starts, committed on its own (so double
claims would show), and ``task_marks`` gets the task's *result*, written through
``ctx.session`` so it is committed with the job's completion, idempotently by key.
"""

from __future__ import annotations

import os
import time

import sqlalchemy as sa

from app.schemas.tasks import TrainPayload
from app.services.job_types import WAIT_FOR_CHILDREN, TaskContext

META = sa.MetaData()
TASK_RUNS = sa.Table(
    "test_task_runs",
    META,
    sa.Column("id", sa.Integer, primary_key=True),
    sa.Column("job_id", sa.Integer, nullable=False),
    sa.Column("worker_id", sa.String(128), nullable=False),
    sa.Column("attempt", sa.Integer, nullable=False),
    sa.Column("pid", sa.Integer, nullable=False),
)
TASK_MARKS = sa.Table(
    "test_task_marks",
    META,
    sa.Column("key", sa.String(64), primary_key=True),
    sa.Column("job_id", sa.Integer, nullable=False),
)

SAMPLE_TASKS = {
    "test.record": "tests.worker.sample_tasks:record",
    "test.sleep_and_mark": "tests.worker.sample_tasks:sleep_and_mark",
    "test.fail": "tests.worker.sample_tasks:fail",
    "test.sleep_unchecked": "tests.worker.sample_tasks:sleep_unchecked",
    "test.fail_once": "tests.worker.sample_tasks:fail_once",
    "test.square": "tests.worker.sample_tasks:square",
    "test.sum_squares": "tests.worker.sample_tasks:sum_squares",
    "test.bad_result": "tests.worker.sample_tasks:bad_result",
    "test.write_then_progress": "tests.worker.sample_tasks:write_then_progress",
    "test.stages": "tests.worker.sample_tasks:stages",
}


def _record_start(ctx: TaskContext) -> None:
    with ctx.session.get_bind().connect() as conn:
        conn.execute(
            TASK_RUNS.insert().values(
                job_id=ctx.job_id, worker_id=ctx.worker_id, attempt=ctx.attempt, pid=os.getpid()
            )
        )
        conn.commit()


def record(ctx: TaskContext, payload: dict) -> dict:
    """Record that this attempt started; succeed at once."""
    _record_start(ctx)
    return {"n": payload.get("n")}


def sleep_and_mark(ctx: TaskContext, payload: dict) -> dict:
    """Sleep ``sleep_s`` in small steps (reporting progress), then write mark ``key``."""
    _record_start(ctx)
    total = float(payload.get("sleep_s", 1.0))
    start = time.monotonic()
    while (elapsed := time.monotonic() - start) < total:
        ctx.progress(elapsed / total, f"slept {elapsed:.1f} of {total:.1f} s")
        ctx.check_cancelled()
        time.sleep(0.02)
    key = payload["key"]
    exists = ctx.session.execute(sa.select(TASK_MARKS.c.key).where(TASK_MARKS.c.key == key)).first()
    if exists is None:
        ctx.session.execute(TASK_MARKS.insert().values(key=key, job_id=ctx.job_id))
    ctx.progress(1.0, "marked")
    return {"key": key}


def sleep_unchecked(ctx: TaskContext, payload: dict) -> dict:
    """Sleep without ever calling ``check_cancelled``, then write mark ``key``."""
    _record_start(ctx)
    time.sleep(float(payload.get("sleep_s", 1.0)))
    ctx.session.execute(TASK_MARKS.insert().values(key=payload["key"], job_id=ctx.job_id))
    return {"key": payload["key"]}


def fail(ctx: TaskContext, payload: dict) -> dict:
    _record_start(ctx)
    ctx.session.execute(TASK_MARKS.insert().values(key=f"fail-{ctx.attempt}", job_id=ctx.job_id))
    raise RuntimeError(payload.get("message", "boom"))


def fail_once(ctx: TaskContext, payload: dict) -> dict:
    _record_start(ctx)
    if ctx.attempt == 1:
        raise RuntimeError("first attempt fails")
    return {"attempt": ctx.attempt}


def square(ctx: TaskContext, payload: dict) -> dict:
    _record_start(ctx)
    if payload.get("fail"):
        raise RuntimeError(f"cannot square {payload['x']}")
    return {"y": payload["x"] ** 2}


def sum_squares(ctx: TaskContext, payload: dict) -> dict:
    """Parent: fan out one ``test.square`` child per x, then add the squares."""
    _record_start(ctx)
    if not ctx.resumed:
        ctx.spawn_children(
            "test.square",
            [{"x": x, "fail": x in payload.get("fail", [])} for x in payload["xs"]],
            max_attempts=1,
        )
        return WAIT_FOR_CHILDREN
    ys = [r["y"] for r in ctx.children_results()]
    return {"ys": ys, "sum": sum(ys)}


def stages(ctx: TaskContext, payload: dict) -> dict:
    """Parent of sequential rounds: one ``test.square`` child per x, each after the last."""
    _record_start(ctx)
    done = ctx.children_results() if ctx.resumed else []
    xs = payload["xs"]
    if len(done) < len(xs):
        ctx.spawn_children("test.square", [{"x": xs[len(done)]}], another_round=bool(done))
        return WAIT_FOR_CHILDREN
    return {"ys": [r["y"] for r in done]}


def write_then_progress(ctx: TaskContext, payload: dict) -> dict:
    """Write through the task's session, then report progress several times."""
    ctx.session.execute(TASK_MARKS.insert().values(key="written", job_id=ctx.job_id))
    ctx.session.flush()
    written = [ctx.progress(i / 5, f"step {i}", force=True) for i in range(5)]
    return {"written": written}


def bad_result(ctx: TaskContext, payload: dict) -> object:
    return [1, 2, 3]


def fake_train(ctx: TaskContext, payload: TrainPayload) -> dict:
    """Stand-in for ``models.train``: record a model trained on the current expert labels."""
    from app.tables.labels import Label
    from app.tables.trained_models import TrainedModel

    ids = sorted(
        ctx.session.scalars(
            sa.select(Label.id).where(Label.source == "expert", Label.is_repeat.is_(False))
        )
    )
    ctx.session.execute(sa.update(TrainedModel).values(active=False))
    model = TrainedModel(
        kind=payload.kind,
        training_label_ids=ids,
        n_labels=len(ids),
        artifact=b"",
        active=True,
        decision={"activated": True, "reason": "test"},
    )
    ctx.session.add(model)
    ctx.session.flush()
    return {"model_id": model.id, "n_labels": len(ids)}


SAMPLE_TASKS["models.train"] = "tests.worker.sample_tasks:fake_train"
