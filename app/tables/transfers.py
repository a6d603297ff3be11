"""Style transfers: an input take restyled towards a target (or keyframed targets)."""

from __future__ import annotations

from typing import Any

from sqlalchemy import JSON, ForeignKey, String
from sqlalchemy.orm import Mapped, mapped_column

from app.tables.base import Base, TimestampMixin


class Transfer(TimestampMixin, Base):
    __tablename__ = "transfers"

    id: Mapped[int] = mapped_column(primary_key=True)
    input_take_id: Mapped[int] = mapped_column(ForeignKey("takes.id"), index=True)
    target: Mapped[dict[str, Any] | None] = mapped_column(JSON)  # {flow, weight, time}
    keyframes: Mapped[list[dict[str, Any]] | None] = mapped_column(JSON)
    result_take_id: Mapped[int | None] = mapped_column(ForeignKey("takes.id", ondelete="SET NULL"))
    status: Mapped[str] = mapped_column(String(16), default="queued", index=True)
    report: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    job_id: Mapped[int | None] = mapped_column(ForeignKey("jobs.id", ondelete="SET NULL"))
    created_by_id: Mapped[int | None] = mapped_column(
        ForeignKey("users.id", ondelete="SET NULL"), index=True
    )
