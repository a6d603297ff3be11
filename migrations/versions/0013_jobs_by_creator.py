"""An index for one user's jobs, newest first: ``ix_jobs_created_by`` (created_by_id, id).

Revision ID: 0013
Revises: 0012
Create Date: 2026-12-18 03:40:00

A client's jobs page filters on ``created_by_id`` and orders by ``id``; without an index it
scanned every job: 198 ms with 1,000,000 finished jobs on PostgreSQL
(``bench/bench_job_soak.py``).
"""

from collections.abc import Sequence

from alembic import op

revision: str = "0013"
down_revision: str | Sequence[str] | None = "0012"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_index("ix_jobs_created_by", "jobs", ["created_by_id", "id"])


def downgrade() -> None:
    op.drop_index("ix_jobs_created_by", table_name="jobs")
