"""The retrain schedule's use cases: claim a period, retrain after N labels, and whether the
training labels changed since the last model.

:class:`worker.scheduler.RetrainScheduler` decides *when* (interval or cron periods, the
throttle); this module does every read and write that decision needs, so the worker runs no
SQL of its own. A *period* is an integer chosen by the scheduler. The first caller to insert
the ``scheduler_ticks`` row ``("retrain", period)`` owns it; the others' insert fails on the
primary key and they do nothing (on PostgreSQL the claims are also serialised by a
transaction-level advisory lock, so two adjacent periods cannot both miss each other's job).
The owner enqueues a retrain (through :func:`app.services.training.enqueue_training`, which
also refuses when too few blends are labelled) only when the training labels changed since
the active model (or since a newer candidate that was trained but not activated, so a
rejected candidate is not retrained on the same labels every period) and no retrain is queued
or running already. The row is kept either way, with the job id or NULL, as the record of
that decision.

Every ``n`` label submissions (``label_events`` of kind ``submit``, which only grows)
:func:`retrain_after_labels` enqueues one retrain, deduplicated by the idempotency key
``models.train:None:labels:<count // n>``.
"""

from __future__ import annotations

import logging
from datetime import UTC, datetime

from sqlalchemy import func, select, text
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, sessionmaker

from app.errors import Conflict
from app.services import jobs as jobs_service
from app.services.jobs import scoped_key
from app.services.training import enqueue_training
from app.tables.jobs import Job, SchedulerLock
from app.tables.labels import Label, LabelEvent
from app.tables.trained_models import TrainedModel

__all__ = [
    "RETRAIN_TASK",
    "claim_retrain_period",
    "labels_changed_since",
    "labels_changed_since_model",
    "retrain_after_labels",
]

logger = logging.getLogger("app.services.retrain_schedule")

RETRAIN_TASK = "models.train"
RETRAIN_LOCK = "retrain"
ADVISORY_KEY = 0x6D735254  # PostgreSQL advisory lock id of the retrain schedule ("msRT")
TRAINING_SOURCES = ("expert", "estimate")


def _reference_time(session: Session, model: TrainedModel) -> datetime | None:
    """When the model's training read its labels: its job's start, else the row's creation."""
    started = None
    if model.job_id is not None:
        started = jobs_service.job_started_at(session, model.job_id)
    return _aware(started or model.created_at)


def labels_changed_since(session: Session, model: TrainedModel) -> bool:
    """Whether any training label was added, revised or deleted since ``model`` was trained.

    Training labels are first ratings (no hidden repeats) by experts and machine estimates.
    A change is a label row updated after the model's training started, a label event
    recorded after it, or a label the model was trained on that no longer exists.
    """
    since = _reference_time(session, model)
    if since is None:
        return True
    latest_label = _aware(
        session.scalar(
            select(func.max(Label.updated_at)).where(
                Label.source.in_(TRAINING_SOURCES), Label.is_repeat.is_(False)
            )
        )
    )
    if latest_label is not None and latest_label > since:
        return True
    latest_event = _aware(session.scalar(select(func.max(LabelEvent.created_at))))
    if latest_event is not None and latest_event > since:
        return True
    used = {int(i) for i in (model.training_label_ids or [])}
    if used:
        present = session.scalar(select(func.count()).select_from(Label).where(Label.id.in_(used)))
        if present != len(used):
            return True
    return False


def labels_changed_since_model(session: Session) -> bool:
    """True when labels changed since the active model and since any newer candidate.

    The newer candidate counts so that a model rejected by the activation rule is not
    retrained on the same labels every period. No model yet: true once any training label
    exists.
    """
    active = session.scalar(
        select(TrainedModel).where(TrainedModel.active.is_(True)).order_by(TrainedModel.id.desc())
    )
    newest = session.scalar(select(TrainedModel).order_by(TrainedModel.id.desc()))
    reference = [m for m in (active, newest) if m is not None]
    if not reference:
        return (
            session.scalar(
                select(Label.id)
                .where(Label.source.in_(TRAINING_SOURCES), Label.is_repeat.is_(False))
                .limit(1)
            )
            is not None
        )
    return all(labels_changed_since(session, m) for m in reference)


def _aware(value: datetime | None) -> datetime | None:
    if value is None:
        return None
    return value if value.tzinfo is not None else value.replace(tzinfo=UTC)


def claim_retrain_period(
    session_factory: sessionmaker[Session], period: int, now: datetime, *, kind: str
) -> Job | None:
    """Claim ``period``; when won and labels changed, enqueue one retrain of ``kind``.

    Returns the job enqueued, or None (another caller owns the period, nothing changed, a
    retrain is in flight, or too few labels).
    """
    with session_factory() as session:
        if session.get_bind().dialect.name == "postgresql":
            # serialise claims across workers for this transaction, so a claim of the next
            # period sees the job a slower claim of this period is about to commit
            session.execute(text("SELECT pg_advisory_xact_lock(:key)"), {"key": ADVISORY_KEY})
        if session.get(SchedulerLock, (RETRAIN_LOCK, period)) is not None:
            return None
        session.add(SchedulerLock(name=RETRAIN_LOCK, period=period, job_id=None, created_at=now))
        try:
            session.flush()
        except IntegrityError:
            session.rollback()  # another worker owns this period
            return None
        job = None
        if jobs_service.active_job_exists(session, RETRAIN_TASK):
            reason = "a retrain is already queued or running"
        elif not labels_changed_since_model(session):
            reason = "labels unchanged since the active model"
        else:
            try:
                # commits the period's row together with the job
                job = enqueue_training(session, kind=kind, idempotency_key=f"schedule:{period}")
            except Conflict as exc:  # too few labels to train on
                reason = f"not retrained: {exc.detail}"
            else:
                lock = session.get(SchedulerLock, (RETRAIN_LOCK, period))
                if lock is not None:
                    lock.job_id = job.id
                reason = f"enqueued job {job.id}"
        try:
            session.commit()
        except IntegrityError:
            session.rollback()
            return None
    logger.info("retrain schedule period %d: %s", period, reason)
    return job


def retrain_after_labels(
    session_factory: sessionmaker[Session], every_n: int, *, kind: str
) -> Job | None:
    """Every ``every_n`` label submissions, enqueue one retrain of ``kind`` (idempotent)."""
    with session_factory() as session:
        submitted = session.scalar(
            select(func.count()).select_from(LabelEvent).where(LabelEvent.kind == "submit")
        )
        bucket = int(submitted or 0) // every_n
        if bucket < 1:
            return None
        key = f"labels:{bucket}"
        if jobs_service.job_with_key_exists(session, scoped_key(RETRAIN_TASK, None, key)):
            return None
        try:
            job = enqueue_training(session, kind=kind, idempotency_key=key)
        except Conflict as exc:
            logger.info("retrain after %d new labels skipped: %s", bucket * every_n, exc.detail)
            return None
    logger.info("retrain after %d new labels: enqueued job %d", bucket * every_n, job.id)
    return job
