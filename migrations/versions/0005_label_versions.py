"""Label versions: each revision of a rating counts up, so an older write cannot pass a newer.

Revision ID: 0005
Revises: 0004
Create Date: 2026-12-17 22:00:00

Existing rows start at version 1. ``PUT /labels/{id}`` with ``If-Match: <version>`` is refused
(409 ``version_mismatch``) when the row has been revised since that version was read.
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0005"
down_revision: str | Sequence[str] | None = "0004"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


# Plain ALTER TABLE on both dialects (SQLite >= 3.35 drops columns): a batch rebuild of
# ``labels`` on SQLite would drop the label_counts triggers of 0003.


def upgrade() -> None:
    op.add_column(
        "labels", sa.Column("version", sa.Integer(), nullable=False, server_default=sa.text("1"))
    )


def downgrade() -> None:
    op.drop_column("labels", "version")
