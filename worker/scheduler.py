"""Scheduled retraining: at most one ``models.train`` job per period, however many workers run.

Every worker calls :meth:`RetrainScheduler.tick` between jobs. A *period* is
``floor(unix_time / retrain_interval_s)``, or, when ``settings.retrain_cron`` is set (five
fields, e.g. ``"*/10 * * * *"``, UTC), the minute of the latest cron match. The first worker to
insert the ``scheduler_ticks`` row ``("retrain", period)`` owns the period; the others' insert
fails on the primary key and they do nothing (on PostgreSQL the ticks are also serialised by
a transaction-level advisory lock, so two adjacent periods cannot both miss each other's
job). The owner enqueues a retrain (through
:func:`app.services.training.enqueue_training`, which also refuses when too few blends are
labelled) only when the training labels changed since the active model (or since a newer
candidate that was trained but not activated, so a rejected candidate is not retrained on the
same labels every period) and no retrain is queued or running already. The row is kept either
way, with the job id or NULL, as the record of that decision.

Independently, every ``retrain_every_n_labels`` new label submissions (``label_events`` of kind
``submit``, which only grows) enqueue one retrain, deduplicated by the idempotency key
``models.train:None:labels:<count // N>``.

Whether the new model becomes active is decided by the training service, not here.

The scheduler also prunes finished jobs older than ``settings.job_retention_s``
(:func:`app.services.jobs.prune_finished_jobs`, in batches of ``job_prune_batch_size``; jobs a
transfer, evaluation, dataset export or import or trained model references are kept), at most
every ``PRUNE_INTERVAL_S`` per worker.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta

from croniter import CroniterBadDateError, CroniterError, croniter
from sqlalchemy import func, select, text
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, sessionmaker

from app.errors import Conflict, InvalidInput
from app.models.base import utcnow
from app.models.jobs import Job, SchedulerLock
from app.models.labels import Label, LabelEvent
from app.models.trained_models import TrainedModel
from app.services import jobs as jobs_service
from app.services.matching import scoped_key
from app.services.training import enqueue_training
from app.settings import Settings

logger = logging.getLogger("worker.scheduler")

RETRAIN_TASK = "models.train"
RETRAIN_LOCK = "retrain"
SCHEDULER_TICK_INTERVAL_S = 5.0
PRUNE_INTERVAL_S = 60.0
ADVISORY_KEY = 0x6D735254  # PostgreSQL advisory lock id of the retrain schedule ("msRT")


# --------------------------------------------------------------------------- cron


@dataclass(frozen=True)
class CronSchedule:
    """A five-field cron expression (minute hour day month weekday; weekday 0 = Sunday, 7 too).

    Parsing and matching are croniter's: ``*``, numbers, ranges ``a-b``, lists ``a,b``, steps
    ``*/n`` / ``a-b/n`` and names (``mon``, ``jan``); as in cron, when both day and weekday
    are restricted a time matches either. Only the five-field form is accepted (croniter would
    also read a seconds and a year field, and ``@daily``), and an expression that can never
    match (``0 0 31 2 *``) is refused here rather than silently never retraining.
    """

    expression: str

    @classmethod
    def parse(cls, expression: str) -> CronSchedule:
        parts = expression.split()
        if len(parts) != 5:
            raise InvalidInput(
                f"cron expression {expression!r} must have 5 fields "
                f"(minute hour day month weekday), got {len(parts)}"
            )
        normalised = " ".join(parts)
        try:
            croniter(normalised, _CRON_PROBE).get_next(datetime)
        except CroniterBadDateError as exc:
            raise InvalidInput(f"cron expression {expression!r} never matches") from exc
        except (CroniterError, ValueError, KeyError) as exc:
            raise InvalidInput(f"cron expression {expression!r}: {exc}") from exc
        return cls(expression=normalised)

    def matches(self, when: datetime) -> bool:
        """Whether the minute of ``when`` (UTC) matches."""
        minute = when.astimezone(UTC).replace(second=0, microsecond=0)
        return bool(croniter.match(self.expression, minute))

    def latest_at_or_before(self, when: datetime) -> datetime:
        """The latest matching minute <= ``when`` (UTC)."""
        minute = when.astimezone(UTC).replace(second=0, microsecond=0)
        # get_prev is strictly before its start: start one minute later to include ``minute``
        return croniter(self.expression, minute + timedelta(minutes=1)).get_prev(datetime)


_CRON_PROBE = datetime(2000, 1, 1, tzinfo=UTC)


# --------------------------------------------------------------------------- label state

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


# --------------------------------------------------------------------------- scheduler


class RetrainScheduler:
    """Enqueue scheduled and label-count retrains; call :meth:`tick` often from every worker.

    Parameters
    ----------
    session_factory : sessionmaker
    settings : Settings
        ``retrain_interval_s`` (0 disables), ``retrain_cron`` (overrides the interval when
        set), ``retrain_every_n_labels`` (0 disables), ``retrain_model_kind``.
    min_interval_s : float
        :meth:`tick` does nothing when called again sooner (pass 0 in tests).
    """

    def __init__(
        self,
        session_factory: sessionmaker[Session],
        settings: Settings,
        *,
        min_interval_s: float = SCHEDULER_TICK_INTERVAL_S,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.session_factory = session_factory
        self.settings = settings
        cron = settings.retrain_cron
        self.cron = CronSchedule.parse(cron) if cron.strip() else None
        self.min_interval_s = min_interval_s
        self._clock = clock
        self._last_tick: float | None = None
        self._last_prune: float | None = None

    def period(self, now: datetime) -> int | None:
        """The schedule period containing ``now``, or None when scheduling is disabled."""
        if self.cron is not None:
            return int(self.cron.latest_at_or_before(now).timestamp() // 60)
        interval = self.settings.retrain_interval_s
        if interval <= 0:
            return None
        return int(now.timestamp() // interval)

    def tick(self, now: datetime | None = None) -> list[Job]:
        """Run both triggers once (throttled); return the jobs enqueued by this call."""
        mono = self._clock()
        if self._last_tick is not None and mono - self._last_tick < self.min_interval_s:
            return []
        self._last_tick = mono
        now = now or utcnow()
        jobs = []
        scheduled = self.tick_schedule(now)
        if scheduled is not None:
            jobs.append(scheduled)
        by_labels = self.tick_label_count()
        if by_labels is not None:
            jobs.append(by_labels)
        if self._last_prune is None or mono - self._last_prune >= PRUNE_INTERVAL_S:
            self._last_prune = mono
            self.prune(now)
        return jobs

    def prune(self, now: datetime) -> int:
        """Delete finished jobs older than ``job_retention_s`` (0 keeps them); returns how many."""
        retention = self.settings.job_retention_s
        if retention <= 0:
            return 0
        return jobs_service.prune_finished_jobs(
            self.session_factory,
            older_than=now - timedelta(seconds=retention),
            batch_size=self.settings.job_prune_batch_size,
        )

    def tick_schedule(self, now: datetime) -> Job | None:
        """Claim the current period; when won and labels changed, enqueue one retrain."""
        period = self.period(now)
        if period is None:
            return None
        with self.session_factory() as session:
            if session.get_bind().dialect.name == "postgresql":
                # serialise ticks across workers for this transaction, so a tick of the next
                # period sees the job a slower tick of this period is about to commit
                session.execute(text("SELECT pg_advisory_xact_lock(:key)"), {"key": ADVISORY_KEY})
            exists = session.get(SchedulerLock, (RETRAIN_LOCK, period))
            if exists is not None:
                return None
            lock = SchedulerLock(name=RETRAIN_LOCK, period=period, job_id=None, created_at=now)
            session.add(lock)
            try:
                session.flush()
            except IntegrityError:
                session.rollback()  # another worker owns this period
                return None
            job = None
            if _retrain_in_flight(session):
                reason = "a retrain is already queued or running"
            elif not labels_changed_since_model(session):
                reason = "labels unchanged since the active model"
            else:
                try:
                    # commits the period's row together with the job
                    job = enqueue_training(
                        session,
                        kind=self.settings.retrain_model_kind,
                        idempotency_key=f"schedule:{period}",
                    )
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

    def tick_label_count(self) -> Job | None:
        """Every ``retrain_every_n_labels`` submissions, enqueue one retrain (idempotent)."""
        n = self.settings.retrain_every_n_labels
        if n <= 0:
            return None
        with self.session_factory() as session:
            submitted = session.scalar(
                select(func.count()).select_from(LabelEvent).where(LabelEvent.kind == "submit")
            )
            bucket = int(submitted or 0) // n
            if bucket < 1:
                return None
            key = f"labels:{bucket}"
            if jobs_service.job_with_key_exists(session, scoped_key(RETRAIN_TASK, None, key)):
                return None
            try:
                job = enqueue_training(
                    session, kind=self.settings.retrain_model_kind, idempotency_key=key
                )
            except Conflict as exc:
                logger.info("retrain after %d new labels skipped: %s", bucket * n, exc.detail)
                return None
        logger.info("retrain after %d new labels: enqueued job %d", bucket * n, job.id)
        return job


def _retrain_in_flight(session: Session) -> bool:
    return jobs_service.active_job_exists(session, RETRAIN_TASK)
