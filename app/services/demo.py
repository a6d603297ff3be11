"""Seed (or rebuild) the demo corpus: 12 generated takes x 5 fragments with Effort estimates.

``seed_demo_if_empty`` runs on the first start of an empty database (no takes): it stores the
takes of :func:`app.demo.corpus.demo_corpus` (``source = "demo"``), one fragment per action,
and a machine Effort estimate (``source = "estimate"``) for every fragment, in one
transaction, then queues one ``demo.prepare`` job whose child jobs run content matching,
generate blends (with estimates) and train a first model, one after the other, so training
and transfer can be tried at once. The database part takes a few seconds; the jobs run in
the background worker.

Seeding is idempotent: demo takes already stored (by name) are not stored again, and the
job has a fixed idempotency key per seeding round. ``reset_demo`` deletes everything derived
from the demo takes (fragments, blends, labels, matches, transfers of demo takes, models
trained on the demo skeleton) and seeds again.
"""

from __future__ import annotations

import logging
import time
from typing import Any

from sqlalchemy import delete, func, or_, select, text
from sqlalchemy.orm import Session, sessionmaker

from app.demo.corpus import demo_corpus
from app.schemas.tasks import BlendGenerationPayload, DemoPayload, MatchingPayload, TrainPayload
from app.services.blends import GENERATE_TASK
from app.services.estimates import estimate_motions, store_estimate_values
from app.services.job_types import WAIT_FOR_CHILDREN, TaskContext
from app.services.jobs import count_jobs, enqueue_job
from app.services.matching import MATCHING_TASK
from app.services.takes import add_take_from_motion
from app.services.training import TRAIN_TASK
from app.settings import Settings
from app.style.vocabulary import ALPHA_RANGE
from app.tables import Blend, Fragment, Take, TrainedModel, Transfer

__all__ = [
    "DEMO_BLENDS",
    "DEMO_CLUSTERS",
    "PREPARE_TASK",
    "prepare_demo",
    "reset_demo",
    "seed_demo",
    "seed_demo_if_empty",
]

logger = logging.getLogger(__name__)

PREPARE_TASK = "demo.prepare"
DEMO_CLUSTERS = 5
DEMO_BLENDS = 120
DEMO_SEED = 2006
DEMO_MODEL_KIND = "krr"
_ADVISORY_LOCK = 0x6D736465  # "msde"


def _lock(session: Session) -> None:
    """Serialise concurrent seeding on PostgreSQL (SQLite serialises writers itself)."""
    if session.get_bind().dialect.name == "postgresql":
        session.execute(text("SELECT pg_advisory_xact_lock(:k)"), {"k": _ADVISORY_LOCK})


def _demo_round(session: Session) -> int:
    """How many demo preparation jobs exist: the next round's idempotency key suffix."""
    return count_jobs(session, PREPARE_TASK)


def seed_demo(
    session: Session,
    *,
    n_performers: int | None = None,
    blends: int = DEMO_BLENDS,
    enqueue: bool = True,
) -> dict[str, Any]:
    """Store the demo corpus (skipping takes already present), queue its preparation; commits.

    Returns ``{"takes", "fragments", "estimates", "job_id", "skipped"}``.
    """
    t0 = time.perf_counter()
    _lock(session)
    corpus = demo_corpus() if n_performers is None else demo_corpus(n_performers=n_performers)
    created_takes = created_frags = skipped = 0
    new_fragments: list[tuple[int, Any]] = []
    for item in corpus:
        exists = session.scalar(
            select(Take.id).where(Take.source == "demo", Take.name == item.name).limit(1)
        )
        if exists is not None:
            skipped += 1
            continue
        take = add_take_from_motion(
            session,
            item.motion,
            name=item.name,
            performer=item.performer,
            description=item.description,
            source="demo",
        )
        created_takes += 1
        for start, end, action in item.fragments:
            frag = Fragment(take_id=take.id, start=start, end=end, action=action)
            session.add(frag)
            session.flush()
            new_fragments.append((frag.id, item.motion.slice(start, end)))
            created_frags += 1
    labels = store_estimate_values(
        session, [("fragment", f) for f, _ in new_fragments],
        estimate_motions(session, [m for _, m in new_fragments]),
    )
    job_id = None
    if enqueue and created_takes:
        job = enqueue_job(
            session,
            PREPARE_TASK,
            DemoPayload.build(n_clusters=DEMO_CLUSTERS, blends=blends, seed=DEMO_SEED),
            priority=4,
            idempotency_key=f"{PREPARE_TASK}:{_demo_round(session)}",
        )
        job_id = job.id
    session.commit()
    logger.info(
        "demo corpus: %d takes, %d fragments, %d estimates stored in %.1f s (job %s)",
        created_takes, created_frags, len(labels), time.perf_counter() - t0, job_id,
    )
    return {
        "takes": created_takes,
        "fragments": created_frags,
        "estimates": len(labels),
        "job_id": job_id,
        "skipped": skipped,
    }


def seed_demo_if_empty(
    session_factory: sessionmaker[Session], settings: Settings
) -> dict[str, Any] | None:
    """Seed the demo corpus when the database has no takes at all; else do nothing."""
    if not settings.seed_demo:
        return None
    with session_factory() as session:
        if session.scalar(select(func.count()).select_from(Take)):
            return None
        return seed_demo(session)


def _delete_demo(session: Session) -> dict[str, int]:
    demo_takes = select(Take.id).where(Take.source == "demo")
    frag_ids = list(session.scalars(select(Fragment.id).where(Fragment.take_id.in_(demo_takes))))
    skeleton_ids = set(session.scalars(select(Take.skeleton_id).where(Take.source == "demo")))
    transfers = session.execute(
        select(Transfer.id, Transfer.result_take_id).where(Transfer.input_take_id.in_(demo_takes))
    ).all()
    result_takes = [r for _, r in transfers if r is not None]
    n_blends = session.execute(
        delete(Blend).where(
            or_(Blend.fragment_i_id.in_(frag_ids), Blend.fragment_j_id.in_(frag_ids))
        )
    ).rowcount
    session.execute(delete(Transfer).where(Transfer.id.in_([t for t, _ in transfers])))
    n_models = 0
    for row in session.scalars(select(TrainedModel)):
        if (row.hyperparameters or {}).get("skeleton_id") in skeleton_ids:
            session.delete(row)
            n_models += 1
    session.execute(delete(Fragment).where(Fragment.id.in_(frag_ids)))
    n_takes = session.execute(
        delete(Take).where(or_(Take.source == "demo", Take.id.in_(result_takes)))
    ).rowcount
    session.flush()
    return {"takes": n_takes, "fragments": len(frag_ids), "blends": n_blends, "models": n_models}


def reset_demo(
    session_factory: sessionmaker[Session],
    settings: Settings,
    *,
    n_performers: int | None = None,
    blends: int = DEMO_BLENDS,
) -> dict[str, Any]:
    """Delete the demo corpus and everything derived from it, then seed it again."""
    with session_factory() as session:
        _lock(session)
        removed = _delete_demo(session)
        session.commit()
        seeded = seed_demo(session, n_performers=n_performers, blends=blends)
    return {"removed": removed, "seeded": seeded}


def prepare_demo(ctx: TaskContext, payload: DemoPayload) -> dict:
    """Task ``demo.prepare``: matching, then blends with estimates, then a first model.

    Each stage is an ordinary job of its own (``matching.run``, ``blends.generate``,
    ``models.train``), spawned as this job's child when the stage before has succeeded, so
    each commits with its own completion, shows its own progress and is retried on its own;
    a failed stage fails the preparation.
    """
    stages = [
        (MATCHING_TASK, MatchingPayload.build(n_clusters=payload.n_clusters)),
        (
            GENERATE_TASK,
            BlendGenerationPayload.build(
                strategy="random", count=payload.blends, alpha_min=ALPHA_RANGE[0],
                alpha_max=ALPHA_RANGE[1], seed=payload.seed, estimate=True,
            ),
        ),
        (TRAIN_TASK, TrainPayload.build(kind=DEMO_MODEL_KIND)),
    ]
    done = ctx.children_results() if ctx.resumed else []
    if len(done) < len(stages):
        kind, stage_payload = stages[len(done)]
        ctx.progress(len(done) / len(stages), f"stage {len(done) + 1} of 3: {kind}", force=True)
        ctx.spawn_children(kind, [stage_payload], another_round=bool(done))
        return WAIT_FOR_CHILDREN
    matching, made, trained = done[: len(stages)]
    return {
        "clusters": matching["n_clusters"],
        "blends": made["n_blends"],
        "flagged": made["flagged"],
        "model_id": trained["model_id"],
        "cv_scores": trained["cv_scores"],
    }
