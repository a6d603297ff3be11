"""Library import: ``library_files`` records each BVH file imported from a directory, so a
second run (or a run resumed after a crash) imports only the files not yet stored.

Revision ID: 0012
Revises: 0011
Create Date: 2026-12-18 03:00:00
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0012"
down_revision: str | Sequence[str] | None = "0011"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_table(
        "library_files",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("path_key", sa.String(length=64), nullable=False),
        sa.Column("root_key", sa.String(length=64), nullable=False),
        sa.Column("root", sa.Text(), nullable=False),
        sa.Column("path", sa.Text(), nullable=False),
        sa.Column("size", sa.BigInteger(), nullable=False),
        sa.Column("content_hash", sa.String(length=64), nullable=False),
        sa.Column("action", sa.String(length=128), nullable=True),
        sa.Column("take_id", sa.Integer(), nullable=False),
        sa.Column("imported_at", sa.DateTime(timezone=True), nullable=False),
        sa.ForeignKeyConstraint(
            ["take_id"], ["takes.id"], name=op.f("fk_library_files_take_id_takes"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_library_files")),
        sa.UniqueConstraint("path_key", name=op.f("uq_library_files_path_key")),
    )
    op.create_index(op.f("ix_library_files_root_key"), "library_files", ["root_key"])
    op.create_index(op.f("ix_library_files_take_id"), "library_files", ["take_id"])


def downgrade() -> None:
    op.drop_index(op.f("ix_library_files_take_id"), table_name="library_files")
    op.drop_index(op.f("ix_library_files_root_key"), table_name="library_files")
    op.drop_table("library_files")
