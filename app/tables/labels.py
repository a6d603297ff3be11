"""Effort labels on items (fragments or blends), their history, and labelling assignments.

An *item* is a fragment or a blend; ``item_key`` is ``"f:<id>"`` or ``"b:<id>"`` and carries
the uniqueness rules (NULL foreign keys never collide in a unique constraint):

- ``labels``: one row per (annotator, item, source, is_repeat). A resubmission by the same
  expert revises that row. ``is_repeat`` rows hold the second, hidden rating of an item the
  expert had already labelled (test-retest); they never count as training labels.
  Machine estimates have ``source = 'estimate'`` and no annotator; a partial unique index
  keeps at most one estimate per item.
- ``label_events``: append-only history of every submission, revision and deletion.
- ``label_counts``: the number of first expert ratings (``source = 'expert'``, not a
  repeat) of each item that has any, kept by database triggers on ``labels`` (migration
  0003), so choosing the next item does not count every label on every request.
- ``label_queue``: one row per fragment and blend, kept by triggers on ``fragments``,
  ``blends`` and ``label_counts`` (migration 0009): its content cluster, whether it is
  handed out (``labelable``), its first ratings ``n``, its information ``score`` (the active
  model's posterior variance; 0 when unscored) and a fixed ``spread_key``. Its two indexes
  are the order in which ``GET /labels/next`` walks the items
  (:mod:`app.services.label_queue`).
- ``label_queue_clusters``: labelable items per content cluster (``-1``: none), summed over
  shards, for every expert's progress.
- ``label_progress``: each expert's first ratings of labelable items per cluster, kept by
  triggers on ``labels`` and ``label_queue`` (migration 0011).
- ``label_assignments``: the item handed to an expert by ``GET /labels/next`` until they
  submit it (``completed_at``) or skip it (``POST /labels/skip``: ``completed_at`` and
  ``skipped_at``); marks hidden repeats so the submission is stored as the repeat rating.
"""

from __future__ import annotations

from datetime import datetime

from sqlalchemy import (
    Boolean,
    CheckConstraint,
    Float,
    ForeignKey,
    Index,
    Integer,
    String,
    UniqueConstraint,
    text,
)
from sqlalchemy.orm import Mapped, mapped_column

from app.tables.base import Base, TimestampMixin, UTCDateTime, utcnow

LABEL_SOURCES = ("expert", "estimate")
ITEM_TYPES = ("fragment", "blend")

_EXACTLY_ONE_ITEM = (
    "(fragment_id IS NOT NULL AND blend_id IS NULL) "
    "OR (fragment_id IS NULL AND blend_id IS NOT NULL)"
)


def item_key(item_type: str, item_id: int) -> str:
    """``("fragment", 12) -> "f:12"``, ``("blend", 7) -> "b:7"``."""
    if item_type == "fragment":
        return f"f:{int(item_id)}"
    if item_type == "blend":
        return f"b:{int(item_id)}"
    raise ValueError(f"item_type must be 'fragment' or 'blend', got {item_type!r}")


def parse_item_key(key: str) -> tuple[str, int]:
    """Inverse of :func:`item_key`."""
    prefix, _, number = key.partition(":")
    kind = {"f": "fragment", "b": "blend"}.get(prefix)
    if kind is None or not number.isdigit():
        raise ValueError(f"not an item key: {key!r}")
    return kind, int(number)


def _range_check(column: str) -> CheckConstraint:
    return CheckConstraint(f"{column} >= -3 AND {column} <= 3", name=f"{column}_range")


class _ItemMixin:
    """The two nullable item foreign keys and the derived key."""

    item_key: Mapped[str] = mapped_column(String(32), index=True)

    @property
    def item_type(self) -> str:
        return parse_item_key(self.item_key)[0]

    @property
    def item_id(self) -> int:
        return parse_item_key(self.item_key)[1]


class Label(_ItemMixin, TimestampMixin, Base):
    __tablename__ = "labels"

    id: Mapped[int] = mapped_column(primary_key=True)
    annotator_id: Mapped[int | None] = mapped_column(
        ForeignKey("users.id", ondelete="CASCADE"), index=True
    )
    fragment_id: Mapped[int | None] = mapped_column(
        ForeignKey("fragments.id", ondelete="CASCADE"), index=True
    )
    blend_id: Mapped[int | None] = mapped_column(
        ForeignKey("blends.id", ondelete="CASCADE"), index=True
    )
    flow: Mapped[float] = mapped_column(Float)
    weight: Mapped[float] = mapped_column(Float)
    time: Mapped[float] = mapped_column(Float)
    source: Mapped[str] = mapped_column(String(16), default="expert", index=True)
    time_spent_s: Mapped[float | None] = mapped_column(Float)
    is_repeat: Mapped[bool] = mapped_column(Boolean, default=False)
    #: 1 when stored, one more at every revision (taken under the row's write lock)
    version: Mapped[int] = mapped_column(Integer, default=1, server_default=text("1"))

    __table_args__ = (
        UniqueConstraint("annotator_id", "item_key", "source", "is_repeat"),
        # the constraint above cannot do this: estimates have no annotator (NULLs differ)
        Index(
            "uq_labels_one_estimate_per_item",
            "item_key",
            unique=True,
            sqlite_where=text("source = 'estimate'"),
            postgresql_where=text("source = 'estimate'"),
        ),
        CheckConstraint(_EXACTLY_ONE_ITEM, name="one_item"),
        CheckConstraint("source IN ('expert', 'estimate')", name="source"),
        CheckConstraint("source = 'estimate' OR annotator_id IS NOT NULL", name="annotated"),
        _range_check("flow"),
        _range_check("weight"),
        _range_check("time"),
    )


class LabelEvent(_ItemMixin, Base):
    """One submission (``submit``, ``revise``, ``repeat``) or deletion (``delete``)."""

    __tablename__ = "label_events"

    id: Mapped[int] = mapped_column(primary_key=True)
    label_id: Mapped[int | None] = mapped_column(
        ForeignKey("labels.id", ondelete="SET NULL"), index=True
    )
    annotator_id: Mapped[int | None] = mapped_column(
        ForeignKey("users.id", ondelete="CASCADE"), index=True
    )
    fragment_id: Mapped[int | None] = mapped_column(
        ForeignKey("fragments.id", ondelete="CASCADE")
    )
    blend_id: Mapped[int | None] = mapped_column(ForeignKey("blends.id", ondelete="CASCADE"))
    kind: Mapped[str] = mapped_column(String(16))
    flow: Mapped[float | None] = mapped_column(Float)
    weight: Mapped[float | None] = mapped_column(Float)
    time: Mapped[float | None] = mapped_column(Float)
    source: Mapped[str] = mapped_column(String(16), default="expert")
    is_repeat: Mapped[bool] = mapped_column(Boolean, default=False)
    time_spent_s: Mapped[float | None] = mapped_column(Float)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)

    __table_args__ = (
        CheckConstraint("kind IN ('submit', 'revise', 'repeat', 'delete')", name="kind"),
        Index("ix_label_events_annotator_item", "annotator_id", "item_key"),
    )


class LabelCount(Base):
    """First expert ratings per item; written only by the triggers on ``labels``."""

    __tablename__ = "label_counts"

    item_key: Mapped[str] = mapped_column(String(32), primary_key=True)
    n: Mapped[int] = mapped_column(Integer)


class LabelQueueItem(Base):
    """An item as the labelling queue sees it; written only by triggers, except ``score``."""

    __tablename__ = "label_queue"

    item_key: Mapped[str] = mapped_column(String(32), primary_key=True)
    cluster: Mapped[int | None] = mapped_column(Integer)
    labelable: Mapped[bool] = mapped_column(Boolean)
    n: Mapped[int] = mapped_column(Integer, server_default=text("0"))
    #: the active model's summed posterior variance (Effort^2); 0 when unscored
    score: Mapped[float] = mapped_column(Float, server_default=text("0"))
    spread_key: Mapped[int] = mapped_column(Integer)


# items still needing experts: the most advanced, then the most informative first
Index("ix_label_queue_needs_experts", LabelQueueItem.labelable, LabelQueueItem.n.desc(),
      LabelQueueItem.score.desc(), LabelQueueItem.spread_key)
# the others: the least labelled, then the most informative first
Index("ix_label_queue_covered", LabelQueueItem.labelable, LabelQueueItem.n,
      LabelQueueItem.score.desc(), LabelQueueItem.spread_key)


class LabelQueueCluster(Base):
    """Labelable items per content cluster (``-1``: no cluster), in shards summed on read."""

    __tablename__ = "label_queue_clusters"

    cluster: Mapped[int] = mapped_column(Integer, primary_key=True)
    shard: Mapped[int] = mapped_column(Integer, primary_key=True)
    items: Mapped[int] = mapped_column(Integer)


class LabelProgress(Base):
    """An expert's first ratings of labelable items per content cluster (``-1``: none);
    written only by triggers (migration 0011)."""

    __tablename__ = "label_progress"

    annotator_id: Mapped[int] = mapped_column(Integer, primary_key=True)
    cluster: Mapped[int] = mapped_column(Integer, primary_key=True)
    n: Mapped[int] = mapped_column(Integer)


class LabelAssignment(_ItemMixin, Base):
    __tablename__ = "label_assignments"

    id: Mapped[int] = mapped_column(primary_key=True)
    annotator_id: Mapped[int] = mapped_column(
        ForeignKey("users.id", ondelete="CASCADE"), index=True
    )
    fragment_id: Mapped[int | None] = mapped_column(
        ForeignKey("fragments.id", ondelete="CASCADE")
    )
    blend_id: Mapped[int | None] = mapped_column(ForeignKey("blends.id", ondelete="CASCADE"))
    is_repeat: Mapped[bool] = mapped_column(Boolean, default=False)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)
    completed_at: Mapped[datetime | None] = mapped_column(UTCDateTime())
    skipped_at: Mapped[datetime | None] = mapped_column(UTCDateTime())

    __table_args__ = (
        CheckConstraint(_EXACTLY_ONE_ITEM, name="one_item"),
        Index("ix_label_assignments_open", "annotator_id", "completed_at"),
        # the items other experts hold (completed_at IS NULL) without a table scan
        Index("ix_label_assignments_pending", "completed_at", "item_key"),
        Index("ix_label_assignments_skipped", "annotator_id", "skipped_at"),
        # whether the queue handed an item to an expert (their motion reads, app.access)
        Index("ix_label_assignments_annotator_item", "annotator_id", "item_key"),
    )


__all__ = [
    "LabelCount",
    "ITEM_TYPES",
    "LABEL_SOURCES",
    "Label",
    "LabelAssignment",
    "LabelEvent",
    "LabelProgress",
    "LabelQueueCluster",
    "LabelQueueItem",
    "item_key",
    "parse_item_key",
]
