"""At most one machine estimate per item, enforced by a partial unique index.

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-13 10:40:00

The service already stored one estimate row per item (``upsert_estimate``); the index makes
the database refuse a second one from a concurrent writer. Before creating it, duplicate
estimate rows (possible only from such a race) are reduced to the newest.
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0002"
down_revision: str | Sequence[str] | None = "0001"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

INDEX = "uq_labels_one_estimate_per_item"
WHERE = sa.text("source = 'estimate'")


def upgrade() -> None:
    op.execute(
        "DELETE FROM labels WHERE source = 'estimate' AND id NOT IN "
        "(SELECT MAX(id) FROM labels WHERE source = 'estimate' GROUP BY item_key)"
    )
    op.create_index(
        INDEX, "labels", ["item_key"], unique=True, sqlite_where=WHERE, postgresql_where=WHERE
    )


def downgrade() -> None:
    op.drop_index(INDEX, table_name="labels")
