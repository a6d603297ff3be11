"""Accounts: one row per person or API client. Their credentials live in
:mod:`app.tables.auth` (API tokens, login codes, sessions)."""

from __future__ import annotations

import secrets
from datetime import datetime

from sqlalchemy import CheckConstraint, String
from sqlalchemy.orm import Mapped, mapped_column

from app.tables.base import Base, UTCDateTime, utcnow

ROLES = ("admin", "expert", "client")


class User(Base):
    __tablename__ = "users"

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(64), unique=True)
    role: Mapped[str] = mapped_column(String(16))
    # Retired by migration 0006 (tokens moved to ``api_tokens``); nothing reads it. It stays
    # because SQLite cannot drop a UNIQUE column without rebuilding ``users``, and that
    # rebuild would fire the ON DELETE actions of every table pointing at it. New rows get
    # random text that is no token's hash.
    token_hash: Mapped[str] = mapped_column(
        String(64), unique=True, default=lambda: secrets.token_hex(32)
    )
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)

    __table_args__ = (CheckConstraint("role IN ('admin', 'expert', 'client')", name="role"),)
