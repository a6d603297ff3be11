"""Blends: space-time interpolations of two content-matched fragments at one alpha."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import (
    JSON,
    Boolean,
    CheckConstraint,
    Float,
    ForeignKey,
    Integer,
    LargeBinary,
    String,
    UniqueConstraint,
)
from sqlalchemy.orm import Mapped, mapped_column

from app.style.vocabulary import ALPHA_RANGE
from app.tables.base import Base, UTCDateTime, utcnow


class Blend(Base):
    __tablename__ = "blends"

    id: Mapped[int] = mapped_column(primary_key=True)
    fragment_i_id: Mapped[int] = mapped_column(ForeignKey("fragments.id"), index=True)
    fragment_j_id: Mapped[int] = mapped_column(ForeignKey("fragments.id"), index=True)
    alpha: Mapped[float] = mapped_column(Float)
    seed: Mapped[int] = mapped_column(Integer, default=0)
    method: Mapped[str] = mapped_column(String(32), default="space_time")
    n_frames: Mapped[int] = mapped_column(Integer)
    motion_npz: Mapped[bytes] = mapped_column(LargeBinary, deferred=True)
    quality: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    flagged: Mapped[bool] = mapped_column(Boolean, default=False, index=True)
    created_by_job_id: Mapped[int | None] = mapped_column(
        ForeignKey("jobs.id", ondelete="SET NULL"), index=True
    )
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)

    __table_args__ = (
        UniqueConstraint("fragment_i_id", "fragment_j_id", "alpha", "seed"),
        CheckConstraint(
            f"alpha >= {ALPHA_RANGE[0]} AND alpha <= {ALPHA_RANGE[1]}", name="alpha_range"
        ),
        CheckConstraint("n_frames > 0", name="n_frames_positive"),
    )
