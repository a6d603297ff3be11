"""Machine estimates recomputed with the position- and heading-invariant descriptors.

Revision ID: 0004
Revises: 0003
Create Date: 2026-12-14 09:00:00

The stored machine estimates (``labels.source = 'estimate'``) came from descriptors divided
by a body size that counted the distance of the hips from a static helper root, so the same
motion moved 20 m was estimated up to 4 Effort units differently. They are deleted here, and
when the database holds any fragment or blend, one ``estimates.recompute`` job is queued
(idempotency key ``estimates.recompute:0004``); the worker then stores a new estimate for
every item that has none. No schema change. Downgrading removes that job row (it cannot
bring the old estimates back); upgrading again deletes the estimates and queues it afresh.
"""

from collections.abc import Sequence
from datetime import UTC, datetime

import sqlalchemy as sa
from alembic import op

revision: str = "0004"
down_revision: str | Sequence[str] | None = "0003"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

TASK = "estimates.recompute"
KEY = f"{TASK}:0004"

jobs = sa.table(
    "jobs",
    sa.column("kind", sa.String),
    sa.column("payload", sa.JSON),
    sa.column("status", sa.String),
    sa.column("priority", sa.Integer),
    sa.column("progress", sa.Float),
    sa.column("message", sa.Text),
    sa.column("attempts", sa.Integer),
    sa.column("max_attempts", sa.Integer),
    sa.column("scheduled_at", sa.DateTime(timezone=True)),
    sa.column("cancel_requested", sa.Boolean),
    sa.column("idempotency_key", sa.String),
    sa.column("created_at", sa.DateTime(timezone=True)),
    sa.column("updated_at", sa.DateTime(timezone=True)),
)


def _any(table: str) -> bool:
    return op.get_bind().execute(sa.text(f"SELECT 1 FROM {table} LIMIT 1")).first() is not None


def upgrade() -> None:
    op.execute("DELETE FROM labels WHERE source = 'estimate'")
    if not (_any("fragments") or _any("blends")):
        return
    op.execute(jobs.delete().where(jobs.c.idempotency_key == KEY))
    now = datetime.now(UTC)
    op.bulk_insert(jobs, [{
        "kind": TASK, "payload": {"reason": "descriptors changed (migration 0004)"},
        "status": "queued", "priority": 2, "progress": 0.0, "message": "", "attempts": 0,
        "max_attempts": 3, "scheduled_at": now, "cancel_requested": False,
        "idempotency_key": KEY, "created_at": now, "updated_at": now,
    }])


def downgrade() -> None:
    op.execute(jobs.delete().where(jobs.c.idempotency_key == KEY))
