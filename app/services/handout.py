"""The hand-out: which item an expert rates next, skipping it, and the expert's progress.

This module decides what an expert is given (a fresh item or a hidden repeat), keeps the
item handed out as the expert's open assignment, and counts their progress. The order of
fresh items (coverage, then information, then spread) and the index walks that find the
first of them are :mod:`app.services.label_queue`'s; this module reads the project's
settings and the expert's state, draws the repeats, and records the assignment. Storing
the rating an expert gives back is :mod:`app.services.labels`'s.

Rules
-----
- Blind: the next item names only ``item_type`` and ``item_id``; no alpha, no source
  fragments, and an estimate only when asked for *and* the project shows estimates.
- Items are fragments and blends that are not flagged. An expert first gets items that
  still need experts (fewer than ``labels_per_item`` labels, counting items other experts
  hold, for up to ``ASSIGNMENT_HOLD_S``), the most advanced first so items complete; then
  any item they have not labelled. Within one coverage rank, the item the active model is
  most unsure of comes first (its stored posterior variance); remaining ties are broken by
  a per-expert start on a hash ring so experts spread. Coverage always wins over
  information, information over spread (:mod:`app.services.label_queue`).
- With probability ``repeat_share`` (seeded per expert and label count, so reproducible)
  the next item is a hidden repeat of an item the expert labelled earlier (not among their
  last few). Its submission is stored as the repeat rating (:mod:`app.services.labels`).
- The item handed out stays the expert's open assignment until they submit it, so asking
  again returns the same item. Skipping it (``skip_item``) closes the assignment as
  skipped: the expert's skipped items go to the back of their queue (after every item they
  have neither labelled nor skipped, the longest-skipped first) and stop counting as held.
- The choice, the counts and the progress are computed in SQL by statements built once
  with bound parameters; a request reads a few rows, not every item and label. How many
  experts rated each item comes from ``label_counts``, which triggers on ``labels`` keep,
  and the choice walks the indexes of ``label_queue`` (triggers keep it too), so its cost
  does not grow with the number of items.
"""

from __future__ import annotations

import random
from dataclasses import dataclass, field
from datetime import datetime, timedelta
from typing import Any

from sqlalchemy import (
    DateTime,
    Integer,
    Select,
    String,
    Subquery,
    and_,
    bindparam,
    cast,
    func,
    insert,
    literal,
    or_,
    select,
    true,
    union_all,
    update,
)
from sqlalchemy.orm import Session

from app.errors import Conflict
from app.services.label_queue import choose_fresh, progress_rows
from app.services.labels import check_item, get_estimate, item_columns
from app.services.project import get_project_settings, motion_url
from app.tables.base import utcnow
from app.tables.blends import Blend
from app.tables.fragments import Fragment
from app.tables.labels import (
    Label,
    LabelAssignment,
    LabelProgress,
    item_key,
    parse_item_key,
)
from app.tables.project import PROJECT_ROW_ID, ProjectSettings
from app.tables.users import User

RECENT_EXCLUDED_FROM_REPEATS = 3  # never repeat one of the expert's last N items
ASSIGNMENT_HOLD_S = 1800.0  # an unsubmitted item counts as "being labelled" this long


@dataclass
class ClusterProgress:
    cluster: int
    labelled: int
    total: int


@dataclass
class Progress:
    labelled: int
    total: int
    clusters: list[ClusterProgress] = field(default_factory=list)


@dataclass
class NextItem:
    item_type: str
    item_id: int
    motion_url: str
    estimate: dict[str, float] | None
    progress: Progress


# --- the item universe ------------------------------------------------------------------
#
# Everything below is chosen and counted in SQL: a request reads a handful of rows, not
# every item and label (the item universe is rebuilt per query from the indexed tables).


def _items_query(*, with_cluster: bool = False, with_order: bool = False) -> Subquery:
    """Every fragment and unflagged blend as ``key`` (``"f:<id>"``/``"b:<id>"``); with the
    content cluster (a blend's is its first fragment's) and/or the stable hand-out order
    (fragments by id, then blends by id)."""

    def columns(prefix: str, order: int, id_column: Any, cluster: Any) -> list[Any]:
        out: list[Any] = [(literal(prefix) + cast(id_column, String)).label("key")]
        if with_cluster:
            out.append(cluster.label("cluster"))
        if with_order:
            out += [literal(order).label("kind_order"), id_column.label("number")]
        return out

    fragments = select(*columns("f:", 0, Fragment.id, Fragment.cluster))
    blends = (
        select(*columns("b:", 1, Blend.id, Fragment.cluster))
        .join(Fragment, Fragment.id == Blend.fragment_i_id)
        .where(Blend.flagged.is_(False))
    )
    return union_all(fragments, blends).subquery("items")


def labelable_items(session: Session) -> dict[str, int | None]:
    """``{item_key: content cluster or None}`` for every fragment and unflagged blend
    (a blend's cluster is its first fragment's)."""
    items = _items_query(with_cluster=True)
    return {key: cluster for key, cluster in session.execute(select(items.c.key, items.c.cluster))}


# The request-path statements are built once with bound parameters: building and
# cache-keying a large statement per request costs more than running it.
_USER = bindparam("user_id", type_=Integer)
_SINCE = bindparam("since", type_=DateTime(timezone=True))

_OWN_FIRST = (
    Label.annotator_id == _USER,
    Label.source == "expert",
    Label.is_repeat.is_(False),
)
_OWN_FIRST_KEYS = select(Label.item_key).where(*_OWN_FIRST)

# items other experts were handed as fresh items less than ASSIGNMENT_HOLD_S ago
_HELD_BY_OTHERS = (
    LabelAssignment.completed_at.is_(None),
    LabelAssignment.annotator_id != _USER,
    LabelAssignment.is_repeat.is_(False),
    LabelAssignment.created_at >= _SINCE,
)
_HELD_COUNTS = (
    select(LabelAssignment.item_key, func.count().label("n"))
    .where(*_HELD_BY_OTHERS)
    .group_by(LabelAssignment.item_key)
)

# labelable: for a row outer-joined to its fragment and blend, is the item still handed out?
_LABELABLE = or_(Fragment.id.is_not(None), and_(Blend.id.is_not(None), Blend.flagged.is_(False)))

_OPEN_ASSIGNMENT = (
    select(LabelAssignment.id, LabelAssignment.item_key, _LABELABLE.label("labelable"))
    .outerjoin(Fragment, Fragment.id == LabelAssignment.fragment_id)
    .outerjoin(Blend, Blend.id == LabelAssignment.blend_id)
    .where(LabelAssignment.annotator_id == _USER, LabelAssignment.completed_at.is_(None))
    .order_by(LabelAssignment.id.desc())
    .limit(1)
)

def _build_state(dialect: str) -> Select:
    """The project's settings, the expert's open assignment and their first-rating and
    repeat counts in one row (one round trip); on PostgreSQL it also switches the rest of the
    transaction to generic plans, for the choice (:func:`app.services.label_queue.choose_fresh`)."""
    open_one = _OPEN_ASSIGNMENT.subquery("open_one")
    n_own, n_repeated = (c.scalar_subquery() for c in _REPEAT_COUNTS_PARTS)
    columns = [
        ProjectSettings.labels_per_item, ProjectSettings.repeat_share,
        ProjectSettings.show_estimates, open_one.c.id, open_one.c.item_key,
        open_one.c.labelable, n_own.label("n_own"), n_repeated.label("n_repeated"),
    ]
    if dialect == "postgresql":
        columns.append(func.set_config("plan_cache_mode", "force_generic_plan", True))
    return (
        select(*columns)
        .select_from(ProjectSettings)
        .outerjoin(open_one, true())
        .where(ProjectSettings.id == PROJECT_ROW_ID)
    )


_REPEAT_COUNTS_PARTS = (
    # the expert's first ratings of labelable items, as the triggers keep them per cluster
    select(func.coalesce(func.sum(LabelProgress.n), 0)).where(LabelProgress.annotator_id == _USER),
    select(func.count(func.distinct(LabelAssignment.item_key)))
    .where(LabelAssignment.annotator_id == _USER, LabelAssignment.is_repeat.is_(True)),
)
_REPEAT_COUNTS = select(*(part.scalar_subquery() for part in _REPEAT_COUNTS_PARTS))
_STATE = {dialect: _build_state(dialect) for dialect in ("sqlite", "postgresql")}

_OWN_IN_ORDER = (
    select(Label.item_key, _LABELABLE)
    .outerjoin(Fragment, Fragment.id == Label.fragment_id)
    .outerjoin(Blend, Blend.id == Label.blend_id)
    .where(*_OWN_FIRST)
    .order_by(Label.id)
)
_REPEATED_KEYS = select(LabelAssignment.item_key).where(
    LabelAssignment.annotator_id == _USER, LabelAssignment.is_repeat.is_(True)
)

def _held_since() -> datetime:
    return utcnow() - timedelta(seconds=ASSIGNMENT_HOLD_S)


def _held_by_others(session: Session, user_id: int) -> dict[str, int]:
    """``{item_key: n}``: the items other experts hold (handed out as fresh items less than
    ``ASSIGNMENT_HOLD_S`` ago and not submitted)."""
    rows = session.connection().execute(_HELD_COUNTS, {"user_id": user_id, "since": _held_since()})
    return {key: int(n) for key, n in rows}


def progress_for(
    session: Session,
    user_id: int,
    items: dict[str, int | None] | None = None,
    own_keys: set[str] | None = None,
) -> Progress:
    """How many items the expert has labelled, overall and per content cluster.

    Without ``items`` (the request path) this is one query: the per-cluster totals the
    triggers keep and the expert's own first ratings; with ``items`` (and optionally the
    expert's labelled keys) it is counted from them.
    """
    per: dict[int | None, list[int]] = {}
    if items is None:
        for cluster, n, done in progress_rows(session, user_id):
            counts = per.setdefault(cluster, [0, 0])
            counts[0] += n
            counts[1] += done
    else:
        if own_keys is None:
            own_keys = set(session.connection().scalars(_OWN_FIRST_KEYS, {"user_id": user_id}))
        for key, cluster in items.items():
            counts = per.setdefault(cluster, [0, 0])
            counts[0] += 1
            counts[1] += key in own_keys
    clusters = [
        ClusterProgress(int(c), per[c][1], per[c][0])
        for c in sorted(c for c in per if c is not None)
    ]
    return Progress(
        labelled=sum(done for _, done in per.values()),
        total=sum(n for n, _ in per.values()),
        clusters=clusters,
    )


def _choose_repeat(
    session: Session, user_id: int, share: float, counts: tuple[int, int] | None = None
) -> str | None:
    """A hidden repeat, drawn with probability ``share`` from the expert's first ratings
    (oldest first, not the last ``RECENT_EXCLUDED_FROM_REPEATS``, not repeated before, still
    labelable); the draw is seeded by the expert and their label and repeat counts (read
    here unless ``counts`` gives them)."""
    if share <= 0:
        return None
    params = {"user_id": user_id}
    if counts is None:
        counts = tuple(session.connection().execute(_REPEAT_COUNTS, params).one())
    n_own, n_repeated = counts
    if not n_own:
        return None
    rng = random.Random(f"repeat|{user_id}|{n_own}|{n_repeated}")
    if rng.random() >= share:
        return None
    own = session.connection().execute(_OWN_IN_ORDER, params).all()
    repeated = set(session.connection().scalars(_REPEATED_KEYS, params))
    candidates = [
        key for key, labelable in own[:-RECENT_EXCLUDED_FROM_REPEATS]
        if labelable and key not in repeated
    ]
    if not candidates:
        return None
    return rng.choice(candidates)


def _choose_fresh(session: Session, user_id: int, labels_per_item: int) -> str | None:
    """The best item the expert has not labelled (one statement; the order, coverage, then
    information, then spread, is :mod:`app.services.label_queue`'s)."""
    return choose_fresh(session, user_id, labels_per_item, _held_since())


def next_item(session: Session, user: User, *, with_estimate: bool = False) -> NextItem | None:
    """The item the expert should label next (see the module rules); None when done."""
    connection = session.connection()
    state_query = _STATE[connection.dialect.name]
    state = connection.execute(state_query, {"user_id": user.id}).first()
    if state is None:  # the settings row is made on first use
        get_project_settings(session)
        state = session.connection().execute(state_query, {"user_id": user.id}).first()
    key = None
    if state.id is not None:
        if state.labelable:
            key = state.item_key
        else:  # its item was flagged since it was handed out
            session.connection().execute(
                update(LabelAssignment)
                .where(LabelAssignment.id == state.id)
                .values(completed_at=utcnow())
            )
    if key is None:
        key = _choose_repeat(
            session, user.id, state.repeat_share, (state.n_own, state.n_repeated)
        )
        is_repeat = key is not None
        if key is None:
            key = choose_fresh(
                session, user.id, state.labels_per_item, _held_since(), set_plan_mode=False
            )
        if key is None:
            session.commit()
            return None
        kind, number = parse_item_key(key)
        session.connection().execute(
            insert(LabelAssignment).values(
                annotator_id=user.id, is_repeat=is_repeat, created_at=utcnow(),
                **item_columns(kind, number),
            )
        )
    kind, number = parse_item_key(key)
    estimate = None
    if with_estimate and state.show_estimates:
        estimate = get_estimate(session, kind, number)
    # read in the same transaction as the assignment (which does not change it): one
    # commit and one connection checkout per call
    progress = progress_for(session, user.id)
    session.commit()
    return NextItem(
        item_type=kind,
        item_id=number,
        motion_url=motion_url(kind, number),
        estimate=estimate,
        progress=progress,
    )


def skip_item(session: Session, user: User, item_type: str, item_id: int) -> None:
    """Put the item handed to the expert back: their open assignment for it is closed as
    skipped, so ``next_item`` hands out another item; skipped items come back to this
    expert only after every item they have not skipped (the longest-skipped first).

    Raises :class:`NotFound` for an unknown item and :class:`Conflict` when the item is not
    currently assigned to the expert (nothing is written then).
    """
    check_item(session, item_type, item_id)
    key = item_key(item_type, item_id)
    now = utcnow()
    closed = session.connection().execute(
        update(LabelAssignment)
        .where(
            LabelAssignment.annotator_id == user.id,
            LabelAssignment.item_key == key,
            LabelAssignment.completed_at.is_(None),
        )
        .values(completed_at=now, skipped_at=now)
    ).rowcount
    if not closed:
        session.rollback()
        raise Conflict(
            f"{item_type} {item_id} is not assigned to user {user.name!r}: only the item "
            "handed out by GET /labels/next can be skipped",
            code="not_assigned",
        )
    session.commit()

