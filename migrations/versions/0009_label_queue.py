"""The labelling queue: one row per item with its first-rating count, its information score
and its spread position, kept by triggers, so choosing an expert's next item is a few index
probes instead of a scan of every item.

Revision ID: 0009
Revises: 0008
Create Date: 2026-12-19 10:00:00

- ``label_queue``: one row per fragment and blend (``item_key``), with the content cluster
  (a blend's is its first fragment's), ``labelable`` (false for flagged blends), ``n`` (first
  expert ratings, copied from ``label_counts``), ``score`` (the active model's posterior
  variance, written by the jobs that train or activate a model; 0 when unscored) and
  ``spread_key`` (a fixed hash of the item in [0, 2^31)). Triggers on ``fragments``,
  ``blends`` and ``label_counts`` keep it, whatever writes them.
- ``label_queue_clusters``: labelable items per cluster (``-1`` for no cluster), the totals
  of every expert's progress. On PostgreSQL each backend adds to its own shard
  (``pg_backend_pid() % 16``), so jobs inserting items of several clusters at once do not
  queue on, or deadlock over, one counter row; readers sum the shards.

On SQLite a later batch rebuild of ``fragments``, ``blends``, ``label_counts`` or
``label_queue`` drops these triggers: alter those tables with plain ALTER TABLE.
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0009"
down_revision: str | Sequence[str] | None = "0008"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

# The spread key: a multiplicative hash of the id (Knuth's constant), blends offset, mod 2^31.
# Both dialects compute it in 64-bit integers and so agree; app.services.label_queue mirrors it.
_FRAGMENT_KEY = "(({id}) * 2654435761) % 2147483648"
_BLEND_KEY = "(({id}) * 2654435761 + 1013904223) % 2147483648"

_SQLITE_QUEUE_UPSERT = (
    "INSERT INTO label_queue (item_key, cluster, labelable, n, score, spread_key) "
    "VALUES ({key}, {cluster}, {labelable}, "
    "coalesce((SELECT n FROM label_counts WHERE item_key = {key}), 0), 0, {spread}) "
    "ON CONFLICT (item_key) DO UPDATE SET cluster = excluded.cluster, "
    "labelable = excluded.labelable, n = excluded.n, score = 0;"
)
_F_KEY = "'f:' || CAST(NEW.id AS TEXT)"
_B_KEY = "'b:' || CAST(NEW.id AS TEXT)"
_BLEND_CLUSTER = "(SELECT cluster FROM fragments WHERE id = NEW.fragment_i_id)"
_SQLITE_TOTALS_ADD = (
    "INSERT INTO label_queue_clusters (cluster, shard, items) "
    "SELECT coalesce(NEW.cluster, -1), 0, 1 WHERE NEW.labelable "
    "ON CONFLICT (cluster, shard) DO UPDATE SET items = items + 1;"
)
_SQLITE_TOTALS_REMOVE = (
    "INSERT INTO label_queue_clusters (cluster, shard, items) "
    "SELECT coalesce(OLD.cluster, -1), 0, -1 WHERE OLD.labelable "
    "ON CONFLICT (cluster, shard) DO UPDATE SET items = items - 1;"
)
SQLITE_TRIGGERS = {
    "label_queue_fragment_insert": "AFTER INSERT ON fragments BEGIN "
    + _SQLITE_QUEUE_UPSERT.format(
        key=_F_KEY, cluster="NEW.cluster", labelable="1",
        spread=_FRAGMENT_KEY.format(id="NEW.id"),
    )
    + " END",
    "label_queue_fragment_cluster": (
        "AFTER UPDATE OF cluster ON fragments BEGIN "
        f"UPDATE label_queue SET cluster = NEW.cluster WHERE item_key = {_F_KEY}; "
        "UPDATE label_queue SET cluster = NEW.cluster WHERE item_key IN "
        "(SELECT 'b:' || CAST(id AS TEXT) FROM blends WHERE fragment_i_id = NEW.id); END"
    ),
    "label_queue_fragment_delete": (
        "AFTER DELETE ON fragments BEGIN "
        "DELETE FROM label_queue WHERE item_key = 'f:' || CAST(OLD.id AS TEXT); END"
    ),
    "label_queue_blend_insert": "AFTER INSERT ON blends BEGIN "
    + _SQLITE_QUEUE_UPSERT.format(
        key=_B_KEY, cluster=_BLEND_CLUSTER, labelable="NOT NEW.flagged",
        spread=_BLEND_KEY.format(id="NEW.id"),
    )
    + " END",
    "label_queue_blend_update": (
        "AFTER UPDATE OF flagged, fragment_i_id ON blends BEGIN "
        f"UPDATE label_queue SET labelable = NOT NEW.flagged, cluster = {_BLEND_CLUSTER} "
        f"WHERE item_key = {_B_KEY}; END"
    ),
    "label_queue_blend_delete": (
        "AFTER DELETE ON blends BEGIN "
        "DELETE FROM label_queue WHERE item_key = 'b:' || CAST(OLD.id AS TEXT); END"
    ),
    "label_queue_count_insert": (
        "AFTER INSERT ON label_counts BEGIN "
        "UPDATE label_queue SET n = NEW.n WHERE item_key = NEW.item_key; END"
    ),
    "label_queue_count_update": (
        "AFTER UPDATE OF n ON label_counts BEGIN "
        "UPDATE label_queue SET n = NEW.n WHERE item_key = NEW.item_key; END"
    ),
    "label_queue_totals_insert": f"AFTER INSERT ON label_queue BEGIN {_SQLITE_TOTALS_ADD} END",
    "label_queue_totals_delete": (
        f"AFTER DELETE ON label_queue BEGIN {_SQLITE_TOTALS_REMOVE} END"
    ),
    "label_queue_totals_update": (
        "AFTER UPDATE OF cluster, labelable ON label_queue BEGIN "
        f"{_SQLITE_TOTALS_REMOVE} {_SQLITE_TOTALS_ADD} END"
    ),
}

_PG_QUEUE_UPSERT = (
    "INSERT INTO label_queue (item_key, cluster, labelable, n, score, spread_key) "
    "VALUES ({key}, {cluster}, {labelable}, "
    "coalesce((SELECT n FROM label_counts WHERE item_key = {key}), 0), 0, {spread}) "
    "ON CONFLICT (item_key) DO UPDATE SET cluster = EXCLUDED.cluster, "
    "labelable = EXCLUDED.labelable, n = EXCLUDED.n, score = 0;"
)
POSTGRES_FUNCTIONS = {
    "label_queue_fragment_sync": f"""
BEGIN
    IF TG_OP = 'INSERT' THEN
        {_PG_QUEUE_UPSERT.format(
            key=_F_KEY, cluster="NEW.cluster", labelable="true",
            spread=_FRAGMENT_KEY.format(id="NEW.id::bigint"),
        )}
    ELSIF TG_OP = 'UPDATE' THEN
        UPDATE label_queue SET cluster = NEW.cluster WHERE item_key = {_F_KEY};
        UPDATE label_queue SET cluster = NEW.cluster WHERE item_key IN
            (SELECT 'b:' || CAST(id AS TEXT) FROM blends WHERE fragment_i_id = NEW.id);
    ELSE
        DELETE FROM label_queue WHERE item_key = 'f:' || CAST(OLD.id AS TEXT);
    END IF;
    RETURN NULL;
END""",
    "label_queue_blend_sync": f"""
BEGIN
    IF TG_OP = 'INSERT' THEN
        {_PG_QUEUE_UPSERT.format(
            key=_B_KEY, cluster=_BLEND_CLUSTER, labelable="NOT NEW.flagged",
            spread=_BLEND_KEY.format(id="NEW.id::bigint"),
        )}
    ELSIF TG_OP = 'UPDATE' THEN
        UPDATE label_queue SET labelable = NOT NEW.flagged, cluster = {_BLEND_CLUSTER}
        WHERE item_key = {_B_KEY};
    ELSE
        DELETE FROM label_queue WHERE item_key = 'b:' || CAST(OLD.id AS TEXT);
    END IF;
    RETURN NULL;
END""",
    "label_queue_count_sync": """
BEGIN
    UPDATE label_queue SET n = NEW.n WHERE item_key = NEW.item_key;
    RETURN NULL;
END""",
    "label_queue_totals_sync": """
DECLARE
    s integer := pg_backend_pid() % 16;
BEGIN
    IF TG_OP IN ('DELETE', 'UPDATE') AND OLD.labelable THEN
        INSERT INTO label_queue_clusters (cluster, shard, items)
        VALUES (coalesce(OLD.cluster, -1), s, -1)
        ON CONFLICT (cluster, shard) DO UPDATE SET items = label_queue_clusters.items - 1;
    END IF;
    IF TG_OP IN ('INSERT', 'UPDATE') AND NEW.labelable THEN
        INSERT INTO label_queue_clusters (cluster, shard, items)
        VALUES (coalesce(NEW.cluster, -1), s, 1)
        ON CONFLICT (cluster, shard) DO UPDATE SET items = label_queue_clusters.items + 1;
    END IF;
    RETURN NULL;
END""",
}
POSTGRES_TRIGGERS = {
    "label_queue_fragment_insert_delete": (
        "AFTER INSERT OR DELETE ON fragments", "label_queue_fragment_sync"),
    "label_queue_fragment_cluster": (
        "AFTER UPDATE OF cluster ON fragments", "label_queue_fragment_sync"),
    "label_queue_blend_insert_delete": (
        "AFTER INSERT OR DELETE ON blends", "label_queue_blend_sync"),
    "label_queue_blend_update": (
        "AFTER UPDATE OF flagged, fragment_i_id ON blends", "label_queue_blend_sync"),
    "label_queue_count": ("AFTER INSERT OR UPDATE OF n ON label_counts", "label_queue_count_sync"),
    "label_queue_totals_insert_delete": (
        "AFTER INSERT OR DELETE ON label_queue", "label_queue_totals_sync"),
    "label_queue_totals_update": (
        "AFTER UPDATE OF cluster, labelable ON label_queue", "label_queue_totals_sync"),
}


def upgrade() -> None:
    op.create_table(
        "label_queue",
        sa.Column("item_key", sa.String(length=32), nullable=False),
        sa.Column("cluster", sa.Integer(), nullable=True),
        sa.Column("labelable", sa.Boolean(), nullable=False),
        sa.Column("n", sa.Integer(), server_default=sa.text("0"), nullable=False),
        sa.Column("score", sa.Float(), server_default=sa.text("0"), nullable=False),
        sa.Column("spread_key", sa.Integer(), nullable=False),
        sa.PrimaryKeyConstraint("item_key", name=op.f("pk_label_queue")),
    )
    op.create_index(
        "ix_label_queue_needs_experts",
        "label_queue",
        ["labelable", sa.text("n DESC"), sa.text("score DESC"), "spread_key"],
    )
    op.create_index(
        "ix_label_queue_covered",
        "label_queue",
        ["labelable", "n", sa.text("score DESC"), "spread_key"],
    )
    op.create_table(
        "label_queue_clusters",
        sa.Column("cluster", sa.Integer(), nullable=False),
        sa.Column("shard", sa.Integer(), nullable=False),
        sa.Column("items", sa.Integer(), nullable=False),
        sa.PrimaryKeyConstraint("cluster", "shard", name=op.f("pk_label_queue_clusters")),
    )
    true = "true" if op.get_bind().dialect.name == "postgresql" else "1"
    op.execute(
        "INSERT INTO label_queue (item_key, cluster, labelable, n, score, spread_key) "
        f"SELECT 'f:' || CAST(f.id AS TEXT), f.cluster, {true}, coalesce(c.n, 0), 0, "
        f"{_FRAGMENT_KEY.format(id='CAST(f.id AS BIGINT)')} FROM fragments f "
        "LEFT JOIN label_counts c ON c.item_key = 'f:' || CAST(f.id AS TEXT)"
    )
    op.execute(
        "INSERT INTO label_queue (item_key, cluster, labelable, n, score, spread_key) "
        "SELECT 'b:' || CAST(b.id AS TEXT), f.cluster, NOT b.flagged, coalesce(c.n, 0), 0, "
        f"{_BLEND_KEY.format(id='CAST(b.id AS BIGINT)')} FROM blends b "
        "JOIN fragments f ON f.id = b.fragment_i_id "
        "LEFT JOIN label_counts c ON c.item_key = 'b:' || CAST(b.id AS TEXT)"
    )
    op.execute(
        "INSERT INTO label_queue_clusters (cluster, shard, items) "
        "SELECT coalesce(cluster, -1), 0, count(*) FROM label_queue WHERE labelable "
        "GROUP BY coalesce(cluster, -1)"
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
            table = when.rsplit(" ON ", 1)[1]
            op.execute(f"DROP TRIGGER {name} ON {table}")
        for name in POSTGRES_FUNCTIONS:
            op.execute(f"DROP FUNCTION {name}()")
    else:
        for name in SQLITE_TRIGGERS:
            op.execute(f"DROP TRIGGER {name}")
    op.drop_table("label_queue_clusters")
    op.drop_index("ix_label_queue_covered", table_name="label_queue")
    op.drop_index("ix_label_queue_needs_experts", table_name="label_queue")
    op.drop_table("label_queue")
