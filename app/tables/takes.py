"""Takes: whole recordings. The uploaded BVH is kept byte-for-byte; the parsed motion is
stored as ``np.savez_compressed`` bytes (``rotations``, ``translations``, ``frame_time``) so
any worker can read it from the database.
"""

from __future__ import annotations

from datetime import datetime

from sqlalchemy import (
    CheckConstraint,
    Float,
    ForeignKey,
    Integer,
    LargeBinary,
    String,
    Text,
)
from sqlalchemy.orm import Mapped, mapped_column

from app.tables.base import Base, UTCDateTime, utcnow

TAKE_SOURCES = ("upload", "demo", "transfer")


class Take(Base):
    __tablename__ = "takes"

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(255))
    performer: Mapped[str] = mapped_column(String(255), default="", index=True)
    description: Mapped[str] = mapped_column(Text, default="")
    fps: Mapped[float] = mapped_column(Float)
    frame_time: Mapped[float] = mapped_column(Float)  # seconds
    n_frames: Mapped[int] = mapped_column(Integer)
    skeleton_id: Mapped[int] = mapped_column(ForeignKey("skeletons.id"), index=True)
    source: Mapped[str] = mapped_column(String(16), default="upload")
    original_bvh: Mapped[bytes] = mapped_column(LargeBinary, deferred=True)
    motion_npz: Mapped[bytes] = mapped_column(LargeBinary, deferred=True)
    content_hash: Mapped[str] = mapped_column(String(64), index=True)  # sha256 of original_bvh
    created_by_id: Mapped[int | None] = mapped_column(
        ForeignKey("users.id", ondelete="SET NULL"), index=True
    )
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)

    __table_args__ = (
        CheckConstraint("source IN ('upload', 'demo', 'transfer')", name="source"),
        CheckConstraint("n_frames > 0", name="n_frames_positive"),
        CheckConstraint("frame_time > 0", name="frame_time_positive"),
    )
