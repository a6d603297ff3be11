"""The labelling queue: which item an expert gets next, in a few index probes.

Order
-----
An expert's next fresh item is the first, in this order, of the items they have not rated:

1. **Coverage** (as before): items that still need experts (first ratings plus holds by
   other experts below ``labels_per_item``), the most advanced first so items complete;
   then the other items, the least labelled first; items this expert skipped come last,
   the longest-skipped first.
2. **Information**, within one coverage rank: the highest ``score`` first, as stored by
   :func:`refresh_scores` when a model is trained or activated: the core's
   :func:`app.style.active.information_scores` of the item under the active model's own
   GP posterior (kernel ridge, :mod:`app.style.active`): the expected reduction of the
   mean posterior variance over the scored blends from labelling the item, summed over the
   three factors, in Effort^2. The first ``SCORE_GREEDY`` items are a greedy batch, each
   scored given that the items ahead of it are labelled too, so the experts' next labels
   until the next training spread out instead of crowding where the model is most unsure.
   Only blends whose two seeds the model knows carry a score: a fragment is an input of
   the model, not one of its predictions. Unscored items (score 0) come after the scored
   ones of their coverage rank.
   Without an active model every score is 0 and the order is coverage then spread, as it
   was before scores existed.
3. **Spread**, among items still tied: each expert walks a fixed hash ring of the items
   (``spread_key``, a hash of the item) from their own start (a hash of the expert), so
   experts who may take the same items start at different places.

Coverage therefore always wins: an item one rating short of ``labels_per_item`` goes to
the next expert before a more uncertain item nobody has rated, an item another expert holds
is not handed to a second one when one rating is wanted, and a skipped item waits behind
everything else. Information only orders items the coverage rules rank equal, and the
spread only orders items equal in both.

Cost
----
``label_queue`` holds one row per item with its first-rating count ``n`` (copied from
``label_counts``), ``score`` and ``spread_key``, kept by triggers (migration 0009). Its
two indexes are exactly the two coverage orders, so each candidate is the first row of an
index range that passes three index probes (not rated by the expert, not held by another,
not skipped by the expert); the candidates of every rank are compared in one statement.
The work does not grow with the number of items; it grows with the number of rows the walk
passes over at the front of a range, which are the expert's own rated or skipped items and
the items others hold (about ``1 / (1 - share)`` rows, ``share`` the part of the front
rank the expert has already rated). Progress reads per-cluster totals and the expert's own
per-cluster counts, both kept by triggers (``label_queue_clusters``, ``label_progress``).
"""

from __future__ import annotations

import hashlib
import logging
from typing import Any

import numpy as np
from sqlalchemy import (
    BigInteger,
    Column,
    DateTime,
    Float,
    Integer,
    MetaData,
    Select,
    String,
    Table,
    bindparam,
    case,
    cast,
    func,
    insert,
    literal,
    null,
    select,
    true,
    union_all,
    update,
)
from sqlalchemy.orm import Session

from app.tables.blends import Blend
from app.tables.labels import (
    Label,
    LabelAssignment,
    LabelProgress,
    LabelQueueCluster,
    LabelQueueItem,
    item_key,
)

__all__ = [
    "RING",
    "SCORE_CRITERION",
    "SCORE_GREEDY",
    "SCORE_MAX_ROWS",
    "choose_fresh",
    "expert_start",
    "information_scores",
    "progress_rows",
    "refresh_scores",
    "spread_key",
]

logger = logging.getLogger(__name__)

#: The spread ring's size: ``spread_key`` and an expert's start lie in [0, RING).
RING = 2**31
_KNUTH = 2654435761
_BLEND_OFFSET = 1013904223

Q = LabelQueueItem.__table__
_USER = bindparam("user_id", type_=Integer)
_SINCE = bindparam("since", type_=DateTime(timezone=True))
_LABELS_PER_ITEM = bindparam("labels_per_item", type_=Integer)
_START = bindparam("start", type_=BigInteger)


def spread_key(item_type: str, item_id: int) -> int:
    """The item's place on the spread ring, as the triggers of migration 0009 compute it."""
    offset = _BLEND_OFFSET if item_type == "blend" else 0
    return (int(item_id) * _KNUTH + offset) % RING


def expert_start(user_id: int) -> int:
    """Where an expert starts on the spread ring (a stable hash of the expert)."""
    digest = hashlib.blake2b(f"{user_id}|tie".encode(), digest_size=8).digest()
    return (int.from_bytes(digest, "big") >> 1) % RING


# --- the choice -------------------------------------------------------------------------


def _absent(query: Select, outer: Any) -> Any:
    """True when ``query`` (correlated to the row of ``outer``) finds no row, written so that
    both planners walk the queue's index in order and probe each row it passes: a plain NOT
    EXISTS becomes an anti-join for which PostgreSQL read every label of the expert per
    candidate, and ``(subquery) IS NULL`` is estimated to pass 0.5 % of the rows, which made
    it sort the whole range instead. This form is one index probe per row and is estimated
    to pass most rows, as it does."""
    probe = query.correlate(outer).exists()
    return select(literal(1)).where(~probe).correlate(outer).scalar_subquery().is_not(None)


def _not_rated_by_me(table: Any) -> Any:
    return _absent(select(literal(1)).select_from(Label).where(
        Label.annotator_id == _USER, Label.item_key == table.c.item_key,
        Label.source == "expert", Label.is_repeat.is_(False),
    ), table)


def _not_skipped_by_me(table: Any) -> Any:
    return _absent(
        select(literal(1))
        .select_from(LabelAssignment)
        .where(
            LabelAssignment.annotator_id == _USER, LabelAssignment.item_key == table.c.item_key,
            LabelAssignment.skipped_at.is_not(None),
        )
        # SQLite otherwise walks all the expert's skips (annotator_id, skipped_at) per probe
        .with_hint(LabelAssignment, "INDEXED BY ix_label_assignments_annotator_item", "sqlite"),
        table,
    )


_HELD_BY_OTHERS = (
    LabelAssignment.completed_at.is_(None),
    LabelAssignment.annotator_id != _USER,
    LabelAssignment.is_repeat.is_(False),
    LabelAssignment.created_at >= _SINCE,
)


def _not_held_by_others(table: Any) -> Any:
    return _absent(
        select(literal(1)).select_from(LabelAssignment)
        .where(LabelAssignment.item_key == table.c.item_key, *_HELD_BY_OTHERS),
        table,
    )


def _position(spread: Any) -> Any:
    """Distance on the ring from the expert's start, in [0, RING)."""
    return case((spread >= _START, spread - _START), else_=spread - _START + RING)


def _free(table: Any) -> tuple[Any, ...]:
    """Labelable, not rated or skipped by the expert, not held by another."""
    return (
        table.c.labelable == true(),
        _not_rated_by_me(table),
        _not_skipped_by_me(table),
        _not_held_by_others(table),
    )


def _rank_candidates(name: str, needs: bool) -> tuple[Any, Any]:
    """The first free row of one coverage range in its index order, and the first free row
    of that row's (n, score) tie at or after the expert's start on the ring."""
    best_q = Q.alias(f"{name}_q")
    in_range = best_q.c.n < _LABELS_PER_ITEM if needs else best_q.c.n >= _LABELS_PER_ITEM
    n_order = best_q.c.n.desc() if needs else best_q.c.n
    best = (
        select(best_q.c.item_key, best_q.c.n, best_q.c.score, best_q.c.spread_key)
        .where(in_range, *_free(best_q))
        .order_by(n_order, best_q.c.score.desc(), best_q.c.spread_key)
        .limit(1)
        .cte(f"{name}_best")
    )
    alt_q = Q.alias(f"{name}_alt_q")
    alt = (
        select(alt_q.c.item_key, alt_q.c.n, alt_q.c.score, alt_q.c.spread_key)
        .where(
            alt_q.c.labelable == true(),
            alt_q.c.n == select(best.c.n).scalar_subquery(),
            alt_q.c.score == select(best.c.score).scalar_subquery(),
            alt_q.c.spread_key >= _START,
            *_free(alt_q)[1:],
        )
        .order_by(alt_q.c.spread_key)
        .limit(1)
        .cte(f"{name}_alt")
    )
    return best, alt


def _build_choose_fresh() -> Select:
    rows = []
    for name, needs in (("needs", True), ("covered", False)):
        for cte in _rank_candidates(name, needs):
            rows.append(select(
                cte.c.item_key.label("key"),
                literal(0 if needs else 1).label("grp"),
                (-cte.c.n if needs else cte.c.n).label("within"),
                cast(null(), DateTime(timezone=True)).label("skipped_at"),
                cte.c.score.label("score"),
                _position(cte.c.spread_key).label("position"),
            ))
    # items other experts hold (few): their holds count towards coverage
    held = (
        select(LabelAssignment.item_key, func.count().label("h"))
        .where(*_HELD_BY_OTHERS)
        .group_by(LabelAssignment.item_key)
        .cte("held")
    )
    hq = Q.alias("held_q")
    taken = hq.c.n + held.c.h
    needs = taken < _LABELS_PER_ITEM
    rows.append(
        select(
            held.c.item_key,
            case((needs, 0), else_=1),
            case((needs, -taken), else_=taken),
            cast(null(), DateTime(timezone=True)),
            hq.c.score,
            _position(hq.c.spread_key),
        )
        .join(hq, hq.c.item_key == held.c.item_key)
        .where(*_free(hq)[:3])
    )
    # the expert's skipped items (as many as they skipped): the longest-skipped first
    skipped = (
        select(LabelAssignment.item_key, func.max(LabelAssignment.skipped_at).label("at"))
        .where(LabelAssignment.annotator_id == _USER, LabelAssignment.skipped_at.is_not(None))
        .group_by(LabelAssignment.item_key)
        .cte("skipped")
    )
    sq = Q.alias("skipped_q")
    rows.append(
        select(
            skipped.c.item_key, literal(2), literal(0), skipped.c.at, sq.c.score,
            _position(sq.c.spread_key),
        )
        .join(sq, sq.c.item_key == skipped.c.item_key)
        .where(sq.c.labelable == true(), _not_rated_by_me(sq))
    )
    candidates = union_all(*rows).subquery("candidates")
    return (
        select(candidates.c.key)
        .order_by(
            candidates.c.grp, candidates.c.within, candidates.c.skipped_at,
            candidates.c.score.desc(), candidates.c.position,
        )
        .limit(1)
    )


_CHOOSE_FRESH = _build_choose_fresh()


def choose_fresh(
    session: Session, user_id: int, labels_per_item: int, held_since: Any, *,
    set_plan_mode: bool = True,
) -> str | None:
    """The key of the expert's next fresh item (one statement; see the module notes).

    On PostgreSQL the statement runs with a generic plan (``plan_cache_mode`` for the rest of
    the transaction): its plan is the same index walk for every expert, and planning it
    afresh on each call cost 2-10 ms against 0.3-0.5 ms to run it. psycopg prepares a
    statement on its fifth use on a connection, so from then on it is planned once per
    connection. ``set_plan_mode=False``: the caller has set it in this transaction.
    """
    connection = session.connection()
    if set_plan_mode and connection.dialect.name == "postgresql":
        connection.exec_driver_sql("SET LOCAL plan_cache_mode = force_generic_plan")
    return connection.scalar(
        _CHOOSE_FRESH,
        {
            "user_id": user_id,
            "since": held_since,
            "labels_per_item": labels_per_item,
            "start": expert_start(user_id),
        },
    )


# --- progress ---------------------------------------------------------------------------

# (cluster, items, rated by the expert): both kept by triggers, a few rows per cluster
_PROGRESS = union_all(
    select(LabelQueueCluster.cluster, func.sum(LabelQueueCluster.items), literal(0))
    .group_by(LabelQueueCluster.cluster),
    select(LabelProgress.cluster, literal(0), LabelProgress.n)
    .where(LabelProgress.annotator_id == _USER),
)


def progress_rows(session: Session, user_id: int) -> list[tuple[int | None, int, int]]:
    """``[(cluster or None, items, rated by the expert), ...]``, possibly several per cluster
    (to be summed)."""
    rows = session.connection().execute(_PROGRESS, {"user_id": user_id})
    return [
        (None if cluster == -1 else cluster, int(n or 0), int(done)) for cluster, n, done in rows
    ]


# --- information scores -----------------------------------------------------------------

#: The information criterion of the scores (:data:`app.style.active.CRITERIA`).
SCORE_CRITERION = "variance_reduction"
#: The greedy batch of the information order (items scored given the ones before them).
SCORE_GREEDY = 50
#: Most blends ranked by the information criterion; beyond it the rest of largest posterior
#: variance are ranked and the others score 0 (bounds the work of a refresh).
SCORE_MAX_ROWS = 5_000


def information_scores(session: Session) -> tuple[dict[str, float], int | None]:
    """``({blend item key: information score}, active model id)`` for every labelable blend
    whose two seeds the active model knows (:func:`app.style.active.information_scores`;
    see the module notes); ``({}, None)`` without an active model."""
    from app.errors import Conflict
    from app.services.active import _krr_of as uncertainty_model  # the blend planner's
    from app.services.trained_models import active_model, load_model_artifact
    from app.style.active import information_scores as score_rows
    from app.style.features import build_z

    try:
        row = active_model(session)
    except Conflict:
        return {}, None
    artifact = load_model_artifact(row)
    index = {int(f): k for k, f in enumerate(artifact.fragment_ids)}
    E = np.asarray(artifact.fragment_efforts, dtype=np.float64)
    known = np.isfinite(E).all(axis=1)
    blends = session.execute(
        select(Blend.id, Blend.fragment_i_id, Blend.fragment_j_id, Blend.alpha)
        .where(Blend.flagged.is_(False))
        .order_by(Blend.id)
    ).all()
    rows = [
        (bid, index[i], index[j], alpha) for bid, i, j, alpha in blends
        if i in index and j in index and known[index[i]] and known[index[j]]
    ]
    if not rows:
        return {}, int(row.id)
    model = uncertainty_model(session, artifact)
    pairs = np.array([[r[1], r[2]] for r in rows], dtype=np.int64)
    alpha = np.array([r[3] for r in rows], dtype=np.float64)
    Z = build_z(np.asarray(artifact.fragment_coefficients), np.nan_to_num(E), pairs, alpha)
    scores = score_rows(
        model, Z, greedy=SCORE_GREEDY, criterion=SCORE_CRITERION, max_rows=SCORE_MAX_ROWS
    )
    keys = [item_key("blend", r[0]) for r in rows]
    return dict(zip(keys, (float(v) for v in scores), strict=True)), int(row.id)


_SET_SCORE = (  # one item's score (the benches' bulk writes)
    update(LabelQueueItem)
    .where(LabelQueueItem.item_key == bindparam("key"))
    .values(score=bindparam("score"))
)


def _store_scores(session: Session, scores: dict[str, float]) -> None:
    """Write ``scores`` and zero every other score, through a temporary table: a bulk insert
    and two set-based updates, instead of one UPDATE per item."""
    scratch = Table(
        "label_scores_new", MetaData(),
        Column("item_key", String(32), primary_key=True), Column("score", Float),
        prefixes=["TEMPORARY"],
    )
    connection = session.connection()
    scratch.create(connection)
    try:
        if scores:
            connection.execute(
                insert(scratch), [{"item_key": k, "score": v} for k, v in scores.items()]
            )
        new_keys = select(scratch.c.item_key)
        connection.execute(
            update(Q).where(Q.c.score != 0, Q.c.item_key.not_in(new_keys)).values(score=0)
        )
        connection.execute(
            update(Q)
            .where(Q.c.item_key.in_(new_keys))
            .values(score=select(scratch.c.score)
                    .where(scratch.c.item_key == Q.c.item_key).scalar_subquery())
        )
    finally:
        scratch.drop(connection)


def refresh_scores(session: Session) -> dict[str, Any]:
    """Store the active model's information score of every item (0 for the items it cannot
    score, every item 0 without an active model). Flushes; the caller commits.

    Called by the jobs that train and activate models, never on the labelling requests.
    """
    scores, model_id = information_scores(session)
    session.flush()
    _store_scores(session, scores)
    logger.info("labelling queue: %d items scored by model %s", len(scores), model_id)
    return {"model_id": model_id, "scored": len(scores)}


