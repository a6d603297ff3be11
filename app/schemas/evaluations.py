"""Evaluations: the Table 1 protocol."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from pydantic import BaseModel, ConfigDict, Field


class EvaluationCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    splits: int = Field(500, ge=1, le=5000, description="random train/test splits")
    test_size: int = Field(20, ge=1, le=100_000, description="test items per split")
    seed: int = Field(0, ge=0, le=2**31 - 1)


class EvaluationRead(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    status: str
    settings: dict[str, Any]
    report: dict[str, Any] | None
    markdown: str | None
    job_id: int | None
    created_at: datetime


class EvaluationList(BaseModel):
    items: list[EvaluationRead]
    total: int
