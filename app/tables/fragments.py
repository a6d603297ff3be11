"""Fragments: frame ranges of a take with an action name; their motion is sliced from the take.

``content_matches`` stores the all-pairs content distance (DTW SSD) computed by matching.
"""

from __future__ import annotations

from datetime import datetime

from sqlalchemy import (
    Boolean,
    CheckConstraint,
    Float,
    ForeignKey,
    Integer,
    String,
    UniqueConstraint,
)
from sqlalchemy.orm import Mapped, mapped_column

from app.tables.base import Base, UTCDateTime, utcnow


class Fragment(Base):
    __tablename__ = "fragments"

    id: Mapped[int] = mapped_column(primary_key=True)
    take_id: Mapped[int] = mapped_column(ForeignKey("takes.id", ondelete="CASCADE"), index=True)
    start: Mapped[int] = mapped_column(Integer)  # first frame
    end: Mapped[int] = mapped_column(Integer)  # exclusive
    action: Mapped[str] = mapped_column(String(128), index=True)
    cluster: Mapped[int | None] = mapped_column(Integer, index=True)
    is_medoid: Mapped[bool] = mapped_column(Boolean, default=False)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)

    __table_args__ = (
        CheckConstraint('start >= 0 AND "end" > start', name="frame_range"),
    )

    @property
    def n_frames(self) -> int:
        return self.end - self.start


class ContentMatch(Base):
    """Content distance of one unordered fragment pair (``fragment_i_id < fragment_j_id``)."""

    __tablename__ = "content_matches"

    id: Mapped[int] = mapped_column(primary_key=True)
    fragment_i_id: Mapped[int] = mapped_column(
        ForeignKey("fragments.id", ondelete="CASCADE"), index=True
    )
    fragment_j_id: Mapped[int] = mapped_column(
        ForeignKey("fragments.id", ondelete="CASCADE"), index=True
    )
    ssd: Mapped[float] = mapped_column(Float)
    matched: Mapped[bool] = mapped_column(Boolean, default=False)  # same content cluster
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)

    __table_args__ = (
        UniqueConstraint("fragment_i_id", "fragment_j_id"),
        CheckConstraint("fragment_i_id < fragment_j_id", name="ordered_pair"),
    )
