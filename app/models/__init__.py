"""SQLAlchemy tables. Every table module is imported here so ``Base.metadata`` is complete."""

from app.models.base import Base
from app.models.jobs import Job, SchedulerLock, WorkerHeartbeat

__all__ = ["Base", "Job", "SchedulerLock", "WorkerHeartbeat"]
