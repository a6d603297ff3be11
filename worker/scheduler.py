"""Scheduled retraining: at most one ``models.train`` job per period, however many workers run.

Every worker calls :meth:`RetrainScheduler.tick` between jobs. A *period* is
``floor(unix_time / retrain_interval_s)``, or, when ``settings.retrain_cron`` is set (five
fields, e.g. ``"*/10 * * * *"``, UTC), the minute of the latest cron match. The period is
handed to :func:`app.services.retrain_schedule.claim_retrain_period`: the first worker to
claim it owns it, and enqueues a retrain only when the training labels changed since the
active model and none is in flight (the rules are that module's). Independently, every
``retrain_every_n_labels`` submissions :func:`app.services.retrain_schedule.retrain_after_labels`
enqueues one retrain. Whether the new model becomes active is decided by the training service,
not here.

The scheduler also prunes finished jobs older than ``settings.job_retention_s``
(:func:`app.services.jobs.prune_finished_jobs`, in batches of ``job_prune_batch_size``; jobs a
transfer, evaluation, dataset export or import or trained model references are kept), at most
every ``PRUNE_INTERVAL_S`` per worker.

This module decides when; it runs no SQL (the services do).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from typing import TYPE_CHECKING

from croniter import CroniterBadDateError, CroniterError, croniter
from sqlalchemy.orm import Session, sessionmaker

from app.errors import InvalidInput
from app.services import jobs as jobs_service
from app.services import retrain_schedule
from app.settings import Settings
from app.tables.base import utcnow

if TYPE_CHECKING:
    from app.tables.jobs import Job

SCHEDULER_TICK_INTERVAL_S = 5.0
PRUNE_INTERVAL_S = 60.0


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
        return retrain_schedule.claim_retrain_period(
            self.session_factory, period, now, kind=self.settings.retrain_model_kind
        )

    def tick_label_count(self) -> Job | None:
        """Every ``retrain_every_n_labels`` submissions, enqueue one retrain (idempotent)."""
        n = self.settings.retrain_every_n_labels
        if n <= 0:
            return None
        return retrain_schedule.retrain_after_labels(
            self.session_factory, n, kind=self.settings.retrain_model_kind
        )
