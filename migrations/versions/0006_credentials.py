"""Credentials: API tokens in their own table, one-time login codes, server-side sessions.

Revision ID: 0006
Revises: 0005
Create Date: 2026-12-18 09:00:00

Each user's token moves from ``users.token_hash`` to ``api_tokens`` (name ``default``). Its
stored value is the unkeyed SHA-256 of the token (``scheme`` ``sha256``); the first request
with that token re-hashes it with the server secret (``hmac-sha256``), so existing tokens keep
working. ``users.token_hash`` then holds random text and is no longer read: dropping a UNIQUE
column on SQLite needs a rebuild of ``users``, whose DROP TABLE would fire the ON DELETE
actions of every table pointing at users.

Downgrade puts back, for each user, the newest unrevoked token still in the ``sha256`` scheme;
tokens created or re-hashed since the upgrade cannot be turned back into an unkeyed hash, so
those users need a new token after a downgrade.
"""

import secrets
from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0006"
down_revision: str | Sequence[str] | None = "0005"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_table(
        "api_tokens",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("user_id", sa.Integer(), nullable=False),
        sa.Column("name", sa.String(length=64), nullable=False),
        sa.Column("token_hash", sa.String(length=64), nullable=False),
        sa.Column("scheme", sa.String(length=16), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("expires_at", sa.DateTime(timezone=True), nullable=True),
        sa.Column("revoked_at", sa.DateTime(timezone=True), nullable=True),
        sa.CheckConstraint(
            "scheme IN ('hmac-sha256', 'sha256')", name=op.f("ck_api_tokens_scheme")
        ),
        sa.ForeignKeyConstraint(
            ["user_id"], ["users.id"], name=op.f("fk_api_tokens_user_id_users"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_api_tokens")),
        sa.UniqueConstraint("token_hash", name=op.f("uq_api_tokens_token_hash")),
    )
    op.create_index(op.f("ix_api_tokens_user_id"), "api_tokens", ["user_id"])
    op.create_table(
        "login_codes",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("user_id", sa.Integer(), nullable=False),
        sa.Column("code_hash", sa.String(length=64), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("expires_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("used_at", sa.DateTime(timezone=True), nullable=True),
        sa.ForeignKeyConstraint(
            ["user_id"], ["users.id"], name=op.f("fk_login_codes_user_id_users"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_login_codes")),
        sa.UniqueConstraint("code_hash", name=op.f("uq_login_codes_code_hash")),
    )
    op.create_index(op.f("ix_login_codes_user_id"), "login_codes", ["user_id"])
    op.create_index(op.f("ix_login_codes_expires_at"), "login_codes", ["expires_at"])
    op.create_table(
        "sessions",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("user_id", sa.Integer(), nullable=False),
        sa.Column("session_hash", sa.String(length=64), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("expires_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("last_seen", sa.DateTime(timezone=True), nullable=False),
        sa.ForeignKeyConstraint(
            ["user_id"], ["users.id"], name=op.f("fk_sessions_user_id_users"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_sessions")),
        sa.UniqueConstraint("session_hash", name=op.f("uq_sessions_session_hash")),
    )
    op.create_index(op.f("ix_sessions_user_id"), "sessions", ["user_id"])
    op.create_index(op.f("ix_sessions_expires_at"), "sessions", ["expires_at"])

    conn = op.get_bind()
    users = sa.table(
        "users", sa.column("id", sa.Integer), sa.column("token_hash", sa.String),
        sa.column("created_at", sa.DateTime(timezone=True)),
    )
    tokens = sa.table(
        "api_tokens", sa.column("user_id", sa.Integer), sa.column("name", sa.String),
        sa.column("token_hash", sa.String), sa.column("scheme", sa.String),
        sa.column("created_at", sa.DateTime(timezone=True)),
    )
    rows = conn.execute(sa.select(users.c.id, users.c.token_hash, users.c.created_at)).all()
    for user_id, token_hash, created_at in rows:
        conn.execute(
            tokens.insert().values(
                user_id=user_id, name="default", token_hash=token_hash, scheme="sha256",
                created_at=created_at,
            )
        )
        conn.execute(
            users.update().where(users.c.id == user_id).values(token_hash=secrets.token_hex(32))
        )


def downgrade() -> None:
    conn = op.get_bind()
    users = sa.table("users", sa.column("id", sa.Integer), sa.column("token_hash", sa.String))
    tokens = sa.table(
        "api_tokens", sa.column("id", sa.Integer), sa.column("user_id", sa.Integer),
        sa.column("token_hash", sa.String), sa.column("scheme", sa.String),
        sa.column("revoked_at", sa.DateTime(timezone=True)),
    )
    rows = conn.execute(
        sa.select(tokens.c.user_id, tokens.c.token_hash)
        .where(tokens.c.scheme == "sha256", tokens.c.revoked_at.is_(None))
        .order_by(tokens.c.user_id, tokens.c.id.desc())
    ).all()
    restored: set[int] = set()
    for user_id, token_hash in rows:
        if user_id in restored:
            continue
        restored.add(user_id)
        conn.execute(users.update().where(users.c.id == user_id).values(token_hash=token_hash))
    op.drop_index(op.f("ix_sessions_expires_at"), table_name="sessions")
    op.drop_index(op.f("ix_sessions_user_id"), table_name="sessions")
    op.drop_table("sessions")
    op.drop_index(op.f("ix_login_codes_expires_at"), table_name="login_codes")
    op.drop_index(op.f("ix_login_codes_user_id"), table_name="login_codes")
    op.drop_table("login_codes")
    op.drop_index(op.f("ix_api_tokens_user_id"), table_name="api_tokens")
    op.drop_table("api_tokens")
