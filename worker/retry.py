"""Retry decisions for failed job attempts, kept in one small object.

``RetryPolicy.next_attempt_at`` answers one question: after attempt number ``attempts`` failed
with ``exc``, when should the job run again -- or ``None`` when it must be marked ``failed``.
Backoff is exponential: ``backoff_s * 2 ** (attempts - 1)`` seconds, capped at
``max_backoff_s``.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime, timedelta

from app.errors import Conflict, Forbidden, InvalidInput, NotFound, PayloadTooLarge, Unauthorized

#: Errors that say the input or the state is wrong; running the same payload again cannot help
#: (e.g. Conflict: "no model is active", "too few labelled blends").
NON_RETRYABLE: tuple[type[BaseException], ...] = (
    InvalidInput,
    Conflict,
    NotFound,
    Forbidden,
    Unauthorized,
    PayloadTooLarge,
)


@dataclass(frozen=True)
class RetryPolicy:
    """How often and how late a failed job is tried again.

    Parameters
    ----------
    max_attempts : int
        Total number of attempts including the first (>= 1).
    backoff_s : float
        Delay before the second attempt, in seconds; doubles for each further attempt.
    max_backoff_s : float
        Upper bound of the delay, in seconds.
    non_retryable : tuple of exception types
        Failures of these types go straight to ``failed``.
    """

    max_attempts: int = 3
    backoff_s: float = 2.0
    max_backoff_s: float = 300.0
    non_retryable: tuple[type[BaseException], ...] = NON_RETRYABLE

    def __post_init__(self) -> None:
        if self.max_attempts < 1:
            raise ValueError(f"max_attempts must be >= 1, got {self.max_attempts}")
        if self.backoff_s < 0 or self.max_backoff_s < 0:
            raise ValueError(
                f"backoff must be >= 0 s, got backoff_s={self.backoff_s}, "
                f"max_backoff_s={self.max_backoff_s}"
            )

    def delay_s(self, attempts: int) -> float:
        """Seconds to wait after failed attempt number ``attempts`` (1-based)."""
        exponent = max(attempts - 1, 0)
        if self.backoff_s == 0:
            return 0.0
        # cap the exponent so huge attempt numbers cannot overflow a float
        return min(self.backoff_s * 2.0 ** min(exponent, 60), self.max_backoff_s)

    def next_attempt_at(
        self,
        attempts: int,
        now: datetime,
        exc: BaseException | None = None,
        *,
        max_attempts: int | None = None,
    ) -> datetime | None:
        """When to run again after failed attempt number ``attempts``, or None for ``failed``.

        Parameters
        ----------
        attempts : int
            Attempts made so far, including the one that just failed.
        now : datetime
            The current time (UTC, aware).
        exc : BaseException, optional
            The failure; non-retryable types give None at once.
        max_attempts : int, optional
            The job's own limit, overriding ``self.max_attempts``.
        """
        limit = self.max_attempts if max_attempts is None else max_attempts
        if exc is not None and isinstance(exc, self.non_retryable):
            return None
        if attempts >= limit:
            return None
        return now + timedelta(seconds=self.delay_s(attempts))
