"""Jobs and workers as the API shows them."""

from __future__ import annotations

from datetime import datetime
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

JobStatus = Literal["queued", "running", "waiting", "succeeded", "failed", "cancelled"]


class JobRead(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    kind: str = Field(description="task name, e.g. 'transfers.run'")
    status: JobStatus
    priority: int
    progress: float = Field(description="0..1")
    message: str
    attempts: int
    max_attempts: int
    error_type: str | None
    error: str | None
    result: dict[str, Any] | None
    parent_id: int | None
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None


class JobList(BaseModel):
    items: list[JobRead]
    total: int = Field(description="matching jobs, counted up to 10,000 (see total_exact)")
    total_exact: bool = Field(
        True, description="false when more than 10,000 jobs match: total is then 10,000"
    )


class WorkerRead(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    worker_id: str
    hostname: str
    pid: int
    state: str = Field(description="idle | busy | stopping | stopped")
    current_job_id: int | None
    last_seen_at: datetime
    alive: bool = Field(description="heartbeat seen within the liveness window")


class WorkerList(BaseModel):
    items: list[WorkerRead]
    total: int
