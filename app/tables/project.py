"""Project-wide labelling settings (a single row, ``id = 1``) and the Effort anchors."""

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

PROJECT_ROW_ID = 1
DEFAULT_LABELS_PER_ITEM = 2
DEFAULT_REPEAT_SHARE = 0.1
POLES = ("bound", "free", "strong", "light", "sudden", "sustained")


class ProjectSettings(Base):
    __tablename__ = "project_settings"

    id: Mapped[int] = mapped_column(Integer, primary_key=True, default=PROJECT_ROW_ID)
    show_estimates: Mapped[bool] = mapped_column(Boolean, default=False)
    show_anchors: Mapped[bool] = mapped_column(Boolean, default=True)
    labels_per_item: Mapped[int] = mapped_column(Integer, default=DEFAULT_LABELS_PER_ITEM)
    repeat_share: Mapped[float] = mapped_column(Float, default=DEFAULT_REPEAT_SHARE)
    updated_at: Mapped[datetime] = mapped_column(
        UTCDateTime(), default=utcnow, onupdate=utcnow
    )

    __table_args__ = (
        CheckConstraint("id = 1", name="single_row"),
        CheckConstraint("labels_per_item >= 1", name="labels_per_item_positive"),
        CheckConstraint("repeat_share >= 0 AND repeat_share <= 1", name="repeat_share_range"),
    )


class Anchor(Base):
    """An example item shown to experts for one pole of one Effort factor."""

    __tablename__ = "anchors"

    id: Mapped[int] = mapped_column(primary_key=True)
    factor: Mapped[str] = mapped_column(String(16))
    pole: Mapped[str] = mapped_column(String(16))
    item_key: Mapped[str] = mapped_column(String(32))
    fragment_id: Mapped[int | None] = mapped_column(ForeignKey("fragments.id", ondelete="CASCADE"))
    blend_id: Mapped[int | None] = mapped_column(ForeignKey("blends.id", ondelete="CASCADE"))
    updated_at: Mapped[datetime] = mapped_column(
        UTCDateTime(), default=utcnow, onupdate=utcnow
    )

    __table_args__ = (
        UniqueConstraint("factor", "pole"),
        CheckConstraint("factor IN ('flow', 'weight', 'time')", name="factor"),
        CheckConstraint(
            "(fragment_id IS NOT NULL AND blend_id IS NULL) "
            "OR (fragment_id IS NULL AND blend_id IS NOT NULL)",
            name="one_item",
        ),
    )

    @property
    def item_type(self) -> str:
        return "fragment" if self.fragment_id is not None else "blend"

    @property
    def item_id(self) -> int:
        item = self.fragment_id if self.fragment_id is not None else self.blend_id
        if item is None:  # pragma: no cover - excluded by the one_item check constraint
            raise ValueError(f"anchor {self.id} names no item")
        return int(item)
