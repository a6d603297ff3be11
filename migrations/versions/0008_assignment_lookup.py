"""An index on label_assignments (annotator_id, item_key): whether the labelling queue handed
an item to an expert is one index probe (the expert's motion read, app.access.handed_to).

Revision ID: 0008
Revises: 0007
Create Date: 2026-12-18 12:00:00
"""

from collections.abc import Sequence

from alembic import op

revision: str = "0008"
down_revision: str | Sequence[str] | None = "0007"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("label_assignments") as batch_op:
        batch_op.create_index(
            "ix_label_assignments_annotator_item", ["annotator_id", "item_key"], unique=False
        )


def downgrade() -> None:
    with op.batch_alter_table("label_assignments") as batch_op:
        batch_op.drop_index("ix_label_assignments_annotator_item")
