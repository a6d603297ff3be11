"""Library files: each BVH file a library import stored as a take, so a later run of the
same import skips it (and a run that stopped part-way resumes where it was).

``root`` is the imported directory (resolved, absolute) and ``path`` the file's path below
it (POSIX separators); ``path_key`` is the SHA-256 (hex) of ``root + "\\0" + path`` and
carries the unique constraint, so long paths stay indexable on both databases. ``size`` and
``content_hash`` (SHA-256 of the bytes) tell whether the file changed since it was imported.
"""

from __future__ import annotations

from datetime import datetime

from sqlalchemy import BigInteger, ForeignKey, String, Text
from sqlalchemy.orm import Mapped, mapped_column

from app.tables.base import Base, UTCDateTime, utcnow


class LibraryFile(Base):
    __tablename__ = "library_files"

    id: Mapped[int] = mapped_column(primary_key=True)
    path_key: Mapped[str] = mapped_column(String(64), unique=True)
    root_key: Mapped[str] = mapped_column(String(64), index=True)  # SHA-256 of root
    root: Mapped[str] = mapped_column(Text)
    path: Mapped[str] = mapped_column(Text)
    size: Mapped[int] = mapped_column(BigInteger)
    content_hash: Mapped[str] = mapped_column(String(64))
    action: Mapped[str | None] = mapped_column(String(128))
    take_id: Mapped[int] = mapped_column(ForeignKey("takes.id", ondelete="CASCADE"), index=True)
    imported_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)
