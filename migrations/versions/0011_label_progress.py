"""Each expert's first ratings per content cluster, kept by triggers, so an expert's progress
is a few rows to read however many items they have rated.

Revision ID: 0011
Revises: 0010
Create Date: 2026-12-19 11:00:00

``label_progress`` (annotator_id, cluster, n): the expert's first ratings (``source =
'expert'``, not a hidden repeat) of labelable items in that cluster (``-1``: none). Counting
them per request cost 49 ms for an expert with 12,000 ratings on PostgreSQL.

- A rating written, deleted, or changed in kind counts at its item's current queue row
  (``label_queue``), if the item has one and is labelable.
- An item whose cluster or labelable flag changes moves the ratings it has; an item whose
  queue row goes away takes them with it, an item whose row appears brings them.

Whatever order a cascade deletes an item's queue row and its labels in, each rating is
subtracted once: by the label trigger while the queue row exists, else by the queue trigger
while the label exists. On PostgreSQL the label trigger sorts before ``labels_count_*``, so a
submission takes the expert's own progress row before any shared row: no lock cycle with a
job re-clustering items.
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0011"
down_revision: str | Sequence[str] | None = "0010"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

_SQLITE_FIRST = "{row}.source = 'expert' AND {row}.is_repeat = 0"
_SQLITE_LABEL_ADD = (
    "INSERT INTO label_progress (annotator_id, cluster, n) "
    "SELECT {row}.annotator_id, coalesce(q.cluster, -1), {sign}1 FROM label_queue q "
    "WHERE q.item_key = {row}.item_key AND q.labelable AND " + _SQLITE_FIRST + " "
    "ON CONFLICT (annotator_id, cluster) DO UPDATE SET n = n + excluded.n;"
)
_SQLITE_ITEM_MOVE = (
    "INSERT INTO label_progress (annotator_id, cluster, n) "
    "SELECT l.annotator_id, coalesce({row}.cluster, -1), {sign}count(*) FROM labels l "
    "WHERE l.item_key = {row}.item_key AND {row}.labelable AND l.source = 'expert' "
    "AND l.is_repeat = 0 GROUP BY l.annotator_id "
    "ON CONFLICT (annotator_id, cluster) DO UPDATE SET n = n + excluded.n;"
)
SQLITE_TRIGGERS = {
    "label_progress_label_insert": "AFTER INSERT ON labels BEGIN "
    + _SQLITE_LABEL_ADD.format(row="NEW", sign="") + " END",
    "label_progress_label_delete": "AFTER DELETE ON labels BEGIN "
    + _SQLITE_LABEL_ADD.format(row="OLD", sign="-") + " END",
    "label_progress_label_update": "AFTER UPDATE OF item_key, source, is_repeat ON labels BEGIN "
    + _SQLITE_LABEL_ADD.format(row="OLD", sign="-") + " "
    + _SQLITE_LABEL_ADD.format(row="NEW", sign="") + " END",
    "label_progress_item_insert": "AFTER INSERT ON label_queue BEGIN "
    + _SQLITE_ITEM_MOVE.format(row="NEW", sign="") + " END",
    "label_progress_item_delete": "AFTER DELETE ON label_queue BEGIN "
    + _SQLITE_ITEM_MOVE.format(row="OLD", sign="-") + " END",
    "label_progress_item_update": (
        "AFTER UPDATE OF cluster, labelable ON label_queue BEGIN "
        + _SQLITE_ITEM_MOVE.format(row="OLD", sign="-") + " "
        + _SQLITE_ITEM_MOVE.format(row="NEW", sign="") + " END"
    ),
}

POSTGRES_FUNCTIONS = {
    "label_progress_label_sync": """
BEGIN
    IF TG_OP IN ('DELETE', 'UPDATE') AND OLD.source = 'expert' AND NOT OLD.is_repeat THEN
        INSERT INTO label_progress (annotator_id, cluster, n)
        SELECT OLD.annotator_id, coalesce(q.cluster, -1), -1 FROM label_queue q
        WHERE q.item_key = OLD.item_key AND q.labelable
        ON CONFLICT (annotator_id, cluster) DO UPDATE SET n = label_progress.n - 1;
    END IF;
    IF TG_OP IN ('INSERT', 'UPDATE') AND NEW.source = 'expert' AND NOT NEW.is_repeat THEN
        INSERT INTO label_progress (annotator_id, cluster, n)
        SELECT NEW.annotator_id, coalesce(q.cluster, -1), 1 FROM label_queue q
        WHERE q.item_key = NEW.item_key AND q.labelable
        ON CONFLICT (annotator_id, cluster) DO UPDATE SET n = label_progress.n + 1;
    END IF;
    RETURN NULL;
END""",
    "label_progress_item_sync": """
BEGIN
    IF TG_OP IN ('DELETE', 'UPDATE') AND OLD.labelable THEN
        INSERT INTO label_progress (annotator_id, cluster, n)
        SELECT l.annotator_id, coalesce(OLD.cluster, -1), -count(*) FROM labels l
        WHERE l.item_key = OLD.item_key AND l.source = 'expert' AND NOT l.is_repeat
        GROUP BY l.annotator_id
        ON CONFLICT (annotator_id, cluster) DO UPDATE SET n = label_progress.n + EXCLUDED.n;
    END IF;
    IF TG_OP IN ('INSERT', 'UPDATE') AND NEW.labelable THEN
        INSERT INTO label_progress (annotator_id, cluster, n)
        SELECT l.annotator_id, coalesce(NEW.cluster, -1), count(*) FROM labels l
        WHERE l.item_key = NEW.item_key AND l.source = 'expert' AND NOT l.is_repeat
        GROUP BY l.annotator_id
        ON CONFLICT (annotator_id, cluster) DO UPDATE SET n = label_progress.n + EXCLUDED.n;
    END IF;
    RETURN NULL;
END""",
}
POSTGRES_TRIGGERS = {
    "label_progress_label_insert_delete": (
        "AFTER INSERT OR DELETE ON labels", "label_progress_label_sync"),
    "label_progress_label_update": (
        "AFTER UPDATE OF item_key, source, is_repeat ON labels", "label_progress_label_sync"),
    "label_progress_item_insert_delete": (
        "AFTER INSERT OR DELETE ON label_queue", "label_progress_item_sync"),
    "label_progress_item_update": (
        "AFTER UPDATE OF cluster, labelable ON label_queue", "label_progress_item_sync"),
}


def upgrade() -> None:
    op.create_table(
        "label_progress",
        sa.Column("annotator_id", sa.Integer(), nullable=False),
        sa.Column("cluster", sa.Integer(), nullable=False),
        sa.Column("n", sa.Integer(), nullable=False),
        sa.PrimaryKeyConstraint("annotator_id", "cluster", name=op.f("pk_label_progress")),
    )
    first = (
        "l.source = 'expert' AND NOT l.is_repeat"
        if op.get_bind().dialect.name == "postgresql"
        else "l.source = 'expert' AND l.is_repeat = 0"
    )
    op.execute(
        "INSERT INTO label_progress (annotator_id, cluster, n) "
        "SELECT l.annotator_id, coalesce(q.cluster, -1), count(*) FROM labels l "
        f"JOIN label_queue q ON q.item_key = l.item_key WHERE q.labelable AND {first} "
        "GROUP BY l.annotator_id, coalesce(q.cluster, -1)"
    )
    if op.get_bind().dialect.name == "postgresql":
        for name, body in POSTGRES_FUNCTIONS.items():
            op.execute(f"CREATE FUNCTION {name}() RETURNS trigger LANGUAGE plpgsql AS $${body}\n$$")
        for name, (when, function) in POSTGRES_TRIGGERS.items():
            op.execute(f"CREATE TRIGGER {name} {when} FOR EACH ROW EXECUTE FUNCTION {function}()")
    else:
        for name, body in SQLITE_TRIGGERS.items():
            op.execute(f"CREATE TRIGGER {name} {body}")


def downgrade() -> None:
    if op.get_bind().dialect.name == "postgresql":
        for name, (when, _) in POSTGRES_TRIGGERS.items():
            op.execute(f"DROP TRIGGER {name} ON {when.rsplit(' ON ', 1)[1]}")
        for name in POSTGRES_FUNCTIONS:
            op.execute(f"DROP FUNCTION {name}()")
    else:
        for name in SQLITE_TRIGGERS:
            op.execute(f"DROP TRIGGER {name}")
    op.drop_table("label_progress")
