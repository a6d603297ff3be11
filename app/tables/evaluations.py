"""Evaluations: the Table 1 protocol (repeated random splits) and its report."""

from __future__ import annotations

from typing import Any

from sqlalchemy import JSON, ForeignKey, LargeBinary, String, Text
from sqlalchemy.orm import Mapped, mapped_column

from app.tables.base import Base, TimestampMixin

RUN_STATUSES = ("queued", "running", "succeeded", "failed", "cancelled")


class Evaluation(TimestampMixin, Base):
    __tablename__ = "evaluations"

    id: Mapped[int] = mapped_column(primary_key=True)
    settings: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    status: Mapped[str] = mapped_column(String(16), default="queued", index=True)
    report: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    markdown: Mapped[str | None] = mapped_column(Text)
    chart_png: Mapped[bytes | None] = mapped_column(LargeBinary, deferred=True)
    job_id: Mapped[int | None] = mapped_column(ForeignKey("jobs.id", ondelete="SET NULL"))
    created_by_id: Mapped[int | None] = mapped_column(ForeignKey("users.id", ondelete="SET NULL"))
