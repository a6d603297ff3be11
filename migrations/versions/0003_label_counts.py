"""First expert ratings per item, kept by triggers on ``labels``.

Revision ID: 0003
Revises: 0002
Create Date: 2026-12-13 11:10:00

Choosing an expert's next item needs, for every item, how many experts rated it. Counting
``labels`` on each request cost 21-29 ms at 5,000 items and 27,000 labels; the
``label_counts`` table holds the count instead, and triggers keep it right whatever writes
``labels`` (the API, dataset imports, cascades from deleted users or items). Rows are kept
when their count drops to zero.
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0003"
down_revision: str | Sequence[str] | None = "0002"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

# a first rating: an expert's, not a hidden repeat
_SQLITE_FIRST = "{row}.source = 'expert' AND {row}.is_repeat = 0"
_SQLITE_ADD = (
    "INSERT INTO label_counts (item_key, n) SELECT NEW.item_key, 1 WHERE {first} "
    "ON CONFLICT (item_key) DO UPDATE SET n = n + 1;"
)
_SQLITE_REMOVE = "UPDATE label_counts SET n = n - 1 WHERE item_key = OLD.item_key AND {first};"
SQLITE_TRIGGERS = {
    "labels_count_insert": (
        "AFTER INSERT ON labels BEGIN "
        + _SQLITE_ADD.format(first=_SQLITE_FIRST.format(row="NEW"))
        + " END"
    ),
    "labels_count_delete": (
        "AFTER DELETE ON labels BEGIN "
        + _SQLITE_REMOVE.format(first=_SQLITE_FIRST.format(row="OLD"))
        + " END"
    ),
    "labels_count_update": (
        "AFTER UPDATE OF item_key, source, is_repeat ON labels BEGIN "
        + _SQLITE_REMOVE.format(first=_SQLITE_FIRST.format(row="OLD"))
        + " "
        + _SQLITE_ADD.format(first=_SQLITE_FIRST.format(row="NEW"))
        + " END"
    ),
}

POSTGRES_FUNCTION = """
CREATE FUNCTION label_counts_sync() RETURNS trigger LANGUAGE plpgsql AS $$
BEGIN
    IF TG_OP IN ('DELETE', 'UPDATE') AND OLD.source = 'expert' AND NOT OLD.is_repeat THEN
        UPDATE label_counts SET n = n - 1 WHERE item_key = OLD.item_key;
    END IF;
    IF TG_OP IN ('INSERT', 'UPDATE') AND NEW.source = 'expert' AND NOT NEW.is_repeat THEN
        INSERT INTO label_counts (item_key, n) VALUES (NEW.item_key, 1)
        ON CONFLICT (item_key) DO UPDATE SET n = label_counts.n + 1;
    END IF;
    RETURN NULL;
END
$$
"""
POSTGRES_TRIGGERS = {
    "labels_count_insert_delete": "AFTER INSERT OR DELETE ON labels",
    "labels_count_update": "AFTER UPDATE OF item_key, source, is_repeat ON labels",
}


def upgrade() -> None:
    op.create_table(
        "label_counts",
        sa.Column("item_key", sa.String(length=32), nullable=False),
        sa.Column("n", sa.Integer(), nullable=False),
        sa.PrimaryKeyConstraint("item_key", name=op.f("pk_label_counts")),
    )
    if op.get_bind().dialect.name == "postgresql":
        first = "source = 'expert' AND NOT is_repeat"
        op.execute(POSTGRES_FUNCTION)
        for name, when in POSTGRES_TRIGGERS.items():
            op.execute(
                f"CREATE TRIGGER {name} {when} FOR EACH ROW EXECUTE FUNCTION label_counts_sync()"
            )
    else:
        first = "source = 'expert' AND is_repeat = 0"
        for name, body in SQLITE_TRIGGERS.items():
            op.execute(f"CREATE TRIGGER {name} {body}")
    op.execute(
        "INSERT INTO label_counts (item_key, n) "
        f"SELECT item_key, count(*) FROM labels WHERE {first} GROUP BY item_key"
    )


def downgrade() -> None:
    if op.get_bind().dialect.name == "postgresql":
        for name in POSTGRES_TRIGGERS:
            op.execute(f"DROP TRIGGER {name} ON labels")
        op.execute("DROP FUNCTION label_counts_sync()")
    else:
        for name in SQLITE_TRIGGERS:
            op.execute(f"DROP TRIGGER {name}")
    op.drop_table("label_counts")
