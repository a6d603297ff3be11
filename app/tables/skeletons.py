"""Skeletons: takes sharing a skeleton (same ``Skeleton.signature()``) can be blended."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import JSON, Integer, String, Text
from sqlalchemy.orm import Mapped, mapped_column

from app.tables.base import Base, UTCDateTime, utcnow


class SkeletonRow(Base):
    """One blendable skeleton layout.

    ``signature`` is ``app.motion.skeleton.Skeleton.signature()``; ``signature_hash`` is its
    SHA-256 (hex) and carries the unique constraint so that long signatures stay indexable.
    ``joints`` is the hierarchy of the first take seen with this layout:
    ``[{"name", "parent", "offset": [x, y, z], "channels": [...], "end_site": [x, y, z] | None}]``;
    ``channels`` is the per-joint channel layout ``[[channel, ...], ...]``.
    """

    __tablename__ = "skeletons"

    id: Mapped[int] = mapped_column(primary_key=True)
    signature: Mapped[str] = mapped_column(Text)
    signature_hash: Mapped[str] = mapped_column(String(64), unique=True)
    n_joints: Mapped[int] = mapped_column(Integer)
    joints: Mapped[list[dict[str, Any]]] = mapped_column(JSON)
    channels: Mapped[list[list[str]]] = mapped_column(JSON)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)
