"""Labelling: the next item for an expert, submitting and revising labels, progress.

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
  last few). Its submission is stored as the repeat rating (``is_repeat``) for test-retest
  and never replaces the first rating.
- The item handed out stays the expert's open assignment until they submit it, so asking
  again returns the same item. Skipping it (``skip_item``) closes the assignment as
  skipped: the expert's skipped items go to the back of their queue (after every item they
  have neither labelled nor skipped, the longest-skipped first) and stop counting as held.
- The choice, the counts and the progress are computed in SQL by statements built once
  with bound parameters; a request reads a few rows, not every item and label. How many
  experts rated each item comes from ``label_counts``, which triggers on ``labels`` keep,
  and the choice walks the indexes of ``label_queue`` (triggers keep it too), so its cost
  does not grow with the number of items.
- Undoing one's own rating (``delete_label``) hands the item back as the open assignment of
  the kind it was handed out as, so a re-rated repeat stays a repeat and Skip skips it.
- Each expert writes only their own rows; a resubmission revises the row under a row lock,
  and a concurrent double insert by the same expert turns into a revision. No update is
  lost, and the row always holds the last acknowledged write: its ``version`` counts
  writes and its ``updated_at`` is read while the write lock is held. Every submission,
  revision and deletion is appended to ``label_events``.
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
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from app import access
from app.errors import Conflict, InvalidInput, NotFound
from app.models.base import utcnow
from app.models.blends import Blend
from app.models.fragments import Fragment
from app.models.labels import (
    Label,
    LabelAssignment,
    LabelEvent,
    LabelProgress,
    item_key,
    parse_item_key,
)
from app.models.project import PROJECT_ROW_ID, ProjectSettings
from app.models.users import User
from app.services.label_queue import choose_fresh, progress_rows
from app.services.project import get_project_settings, motion_url
from app.style.vocabulary import EFFORT_RANGE, FACTORS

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


def _check_values(values: dict[str, float]) -> dict[str, float]:
    out = {}
    for factor in FACTORS:
        if factor not in values:
            raise InvalidInput(f"{factor} is required")
        v = float(values[factor])
        lo, hi = EFFORT_RANGE
        if not lo <= v <= hi:
            raise InvalidInput(f"{factor} must be in [{lo:g}, {hi:g}], got {v}")
        out[factor] = v
    return out


def _item_columns(item_type: str, item_id: int) -> dict[str, Any]:
    return {
        "item_key": item_key(item_type, item_id),
        "fragment_id": item_id if item_type == "fragment" else None,
        "blend_id": item_id if item_type == "blend" else None,
    }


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


def get_estimate(session: Session, item_type: str, item_id: int) -> dict[str, float] | None:
    """The stored machine estimate (``source = 'estimate'``) of an item, if any."""
    row = session.execute(
        select(Label.flow, Label.weight, Label.time)
        .where(Label.item_key == item_key(item_type, item_id), Label.source == "estimate")
        .order_by(Label.updated_at.desc(), Label.id.desc())
        .limit(1)
    ).first()
    if row is None:
        return None
    return {"flow": row.flow, "weight": row.weight, "time": row.time}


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
                **_item_columns(kind, number),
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
    _check_item(session, item_type, item_id)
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


_ITEM_ID = bindparam("item_id", type_=Integer)
_ITEM_KEY = bindparam("key", type_=String)
_ITEM_EXISTS = {
    "fragment": select(Fragment.id).where(Fragment.id == _ITEM_ID),
    "blend": select(Blend.id).where(Blend.id == _ITEM_ID),
}


def _check_item(session: Session, item_type: str, item_id: int) -> None:
    """:class:`NotFound` unless the fragment or blend exists (reads only its id)."""
    query = _ITEM_EXISTS.get(item_type)
    if query is None:
        raise InvalidInput(f"item_type must be 'fragment' or 'blend', got {item_type!r}")
    if session.connection().scalar(query, {"item_id": item_id}) is None:
        raise NotFound(f"{item_type} {item_id} does not exist")


# --- submitting -------------------------------------------------------------------------


def _event_values(label: Label, kind: str, user_id: int | None) -> dict[str, Any]:
    return {
        "label_id": label.id,
        "annotator_id": user_id,
        "item_key": label.item_key,
        "fragment_id": label.fragment_id,
        "blend_id": label.blend_id,
        "kind": kind,
        "flow": label.flow,
        "weight": label.weight,
        "time": label.time,
        "source": label.source,
        "is_repeat": label.is_repeat,
        "time_spent_s": label.time_spent_s,
    }


def _event(label: Label, kind: str, user_id: int | None) -> LabelEvent:
    return LabelEvent(**_event_values(label, kind, user_id))


_OPEN_FOR_ITEM = (
    LabelAssignment.annotator_id == _USER,
    LabelAssignment.item_key == _ITEM_KEY,
    LabelAssignment.completed_at.is_(None),
)
_CLOSE_OPEN_FOR_ITEM = (
    update(LabelAssignment)
    .where(*_OPEN_FOR_ITEM)
    .values(completed_at=bindparam("closed_at", type_=DateTime(timezone=True)))
)


def _own_rating(is_repeat: bool) -> tuple[Any, ...]:
    """The expert's own first rating (or hidden repeat) of the item."""
    return (
        Label.annotator_id == _USER,
        Label.item_key == _ITEM_KEY,
        Label.source == "expert",
        Label.is_repeat.is_(is_repeat),
    )


_HAS_FIRST_RATING = select(Label.id).where(*_own_rating(False))
# The first write of a submission: counts the own row's version up and so takes its write
# lock (PostgreSQL: the row; SQLite: the writer lock) before the time of the write is read,
# and returns the row (none: a first submission).
_BUMP_OWN = {
    is_repeat: update(Label)
    .where(*_own_rating(is_repeat))
    .values(version=Label.version + 1)
    .returning(Label)
    for is_repeat in (False, True)
}
_BUMP_OPTIONS = {"populate_existing": True, "synchronize_session": False}
# Before a submission, in one round trip: does the item exist, has the expert an open
# assignment of it (and is one a hidden repeat), have they rated it before?
_SUBMIT_STATE = {
    kind: select(
        exists_query.scalar_subquery().label("item"),
        select(func.count()).where(*_OPEN_FOR_ITEM).scalar_subquery().label("open"),
        select(func.count()).where(*_OPEN_FOR_ITEM, LabelAssignment.is_repeat.is_(True))
        .scalar_subquery().label("open_repeats"),
        _HAS_FIRST_RATING.limit(1).scalar_subquery().label("first"),
    )
    for kind, exists_query in _ITEM_EXISTS.items()
}


def submit_label(
    session: Session,
    user: User,
    item_type: str,
    item_id: int,
    values: dict[str, float],
    *,
    time_spent_s: float | None = None,
) -> tuple[Label, bool]:
    """Store the expert's rating of an item; returns ``(label, created)``.

    A second submission for the same item revises the row (``created`` False). When the
    item was handed out as a hidden repeat, the rating is stored as the repeat row instead.
    """
    values = _check_values(values)
    if time_spent_s is not None and time_spent_s < 0:
        raise InvalidInput("time_spent_s must not be negative")
    if item_type not in _ITEM_EXISTS:
        raise InvalidInput(f"item_type must be 'fragment' or 'blend', got {item_type!r}")
    key = item_key(item_type, item_id)
    try:
        return _store_rating(session, user.id, item_type, item_id, key, values, time_spent_s)
    except IntegrityError:
        # the same expert inserted this row concurrently: store it again as a revision
        session.rollback()
        return _store_rating(session, user.id, item_type, item_id, key, values, time_spent_s)


def _store_rating(
    session: Session,
    user_id: int,
    item_type: str,
    item_id: int,
    key: str,
    values: dict[str, float],
    time_spent_s: float | None,
) -> tuple[Label, bool]:
    params: dict[str, Any] = {"user_id": user_id, "key": key, "item_id": item_id}
    state = session.connection().execute(_SUBMIT_STATE[item_type], params).one()
    if state.item is None:
        session.rollback()
        raise NotFound(f"{item_type} {item_id} does not exist")
    is_repeat = bool(state.open_repeats) and state.first is not None
    label = session.scalars(_BUMP_OWN[is_repeat], params, execution_options=_BUMP_OPTIONS).first()
    # read the clock only now, holding the write lock: the later of two concurrent writes
    # is stored last *and* carries the later time and the higher version
    now = utcnow()
    created = label is None
    if label is None:
        label = Label(
            annotator_id=user_id,
            source="expert",
            is_repeat=is_repeat,
            **_item_columns(item_type, item_id),
        )
        session.add(label)
    label.flow, label.weight, label.time = values["flow"], values["weight"], values["time"]
    label.time_spent_s = time_spent_s
    label.updated_at = now
    session.flush()
    if state.open:
        session.connection().execute(_CLOSE_OPEN_FOR_ITEM, {**params, "closed_at": now})
    kind = "repeat" if is_repeat else ("submit" if created else "revise")
    session.connection().execute(insert(LabelEvent).values(_event_values(label, kind, user_id)))
    session.commit()
    return label, created


def _owned(session: Session, user: User, label_id: int, *, lock: bool = False) -> Label:
    label = session.get(Label, label_id, with_for_update=lock)
    access.require(
        label is not None and access.owns(user, label.annotator_id),
        f"label {label_id} does not exist",
    )
    return label


def update_label(
    session: Session,
    user: User,
    label_id: int,
    values: dict[str, float],
    *,
    if_version: int | None = None,
) -> Label:
    """Revise one's own label (admins may revise any).

    With ``if_version`` the revision is refused (:class:`Conflict`, ``version_mismatch``)
    unless the label is still at that version, so a client holding an older copy cannot
    overwrite a newer rating.
    """
    values = _check_values(values)
    label = _owned(session, user, label_id)
    # compare and count up in one write, which also takes the row's write lock
    bump = update(Label).where(Label.id == label_id).values(version=Label.version + 1)
    if if_version is not None:
        bump = bump.where(Label.version == if_version)
    if session.execute(bump).rowcount != 1:
        session.rollback()
        current = session.get(Label, label_id, populate_existing=True)
        raise Conflict(
            f"label {label_id} was revised since version {if_version} (now version "
            f"{current.version if current else '-'}); read it again before changing it",
            code="version_mismatch",
        )
    session.refresh(label)
    label.flow, label.weight, label.time = values["flow"], values["weight"], values["time"]
    label.updated_at = utcnow()
    session.add(_event(label, "revise", user.id))
    session.commit()
    return label


_LAST_ASSIGNMENT_OF_ITEM = (
    select(LabelAssignment)
    .where(
        LabelAssignment.annotator_id == _USER,
        LabelAssignment.item_key == _ITEM_KEY,
        LabelAssignment.is_repeat == bindparam("is_repeat"),
    )
    .order_by(LabelAssignment.id.desc())
    .limit(1)
)


def _hand_back(session: Session, label: Label) -> None:
    """Make the item of an undone expert label its annotator's open assignment again, as
    the same kind (first rating or hidden repeat) it was handed out as: the next submission
    then takes that label's place (a repeat stays a repeat, never a revision of the first
    rating), and skipping it is skipping the clip on the expert's screen."""
    params = {"user_id": label.annotator_id, "key": label.item_key, "is_repeat": label.is_repeat}
    assignment = session.scalar(_LAST_ASSIGNMENT_OF_ITEM, params)
    if assignment is None:  # labelled without being handed out (REST): hand it out now
        kind, number = parse_item_key(label.item_key)
        session.add(LabelAssignment(
            annotator_id=label.annotator_id, is_repeat=label.is_repeat, created_at=utcnow(),
            **_item_columns(kind, number),
        ))
    else:
        assignment.completed_at = None
        assignment.skipped_at = None


def delete_label(session: Session, user: User, label_id: int) -> None:
    """Undo one's own label (admins may delete any); the history keeps a ``delete`` event.

    An expert undoing their own rating gets the item back as their open assignment
    (:func:`_hand_back`); an admin deleting another annotator's label hands nothing out.
    """
    label = _owned(session, user, label_id, lock=True)
    event = _event(label, "delete", user.id)
    event.label_id = None
    session.add(event)
    if label.source == "expert" and label.annotator_id == user.id:
        _hand_back(session, label)
    session.delete(label)
    session.commit()


def list_labels(
    session: Session,
    user: User,
    *,
    item_type: str | None = None,
    item_id: int | None = None,
    annotator_id: int | None = None,
    source: str | None = None,
    include_repeats: bool = False,
    limit: int = 50,
    offset: int = 0,
) -> tuple[list[Label], int]:
    """Labels visible to ``user``: experts see only their own (without the hidden repeats),
    admins everything. Another annotator's labels answer as an unknown annotator (404)."""
    if annotator_id is not None:
        access.require(access.owns(user, annotator_id), f"annotator {annotator_id} not found")
    query = select(Label).where(access.owned_by(user, Label.annotator_id))
    include_repeats = include_repeats and access.sees_hidden_repeats(user)
    if annotator_id is not None:
        query = query.where(Label.annotator_id == annotator_id)
    if item_id is not None and item_type is None:
        raise InvalidInput("item_id needs item_type")
    if item_type is not None:
        if item_id is not None:
            query = query.where(Label.item_key == item_key(item_type, item_id))
        else:
            prefix = "f:%" if item_type == "fragment" else "b:%"
            query = query.where(Label.item_key.like(prefix))
    if source is not None:
        query = query.where(Label.source == source)
    if not include_repeats:
        query = query.where(Label.is_repeat.is_(False))
    total = session.scalar(select(func.count()).select_from(query.subquery())) or 0
    items = session.scalars(query.order_by(Label.id).limit(limit).offset(offset)).all()
    return list(items), int(total)


# --- helpers for other services ---------------------------------------------------------


def upsert_estimate(
    session: Session, item_type: str, item_id: int, values: dict[str, float]
) -> Label:
    """Store (or replace) the machine estimate of an item. Adds and flushes only.

    At most one estimate per item (a partial unique index): when a concurrent writer
    inserted it first, the insert is undone to a savepoint and that row is updated.
    """
    values = _check_values(values)
    key = item_key(item_type, item_id)
    query = select(Label).where(Label.item_key == key, Label.source == "estimate").limit(1)
    label = session.scalar(query)
    if label is None:
        label = Label(annotator_id=None, source="estimate", **_item_columns(item_type, item_id))
        _set_estimate(label, values)
        try:
            with session.begin_nested():
                session.add(label)
        except IntegrityError:
            label = session.scalars(query).one()
        else:
            return label
    _set_estimate(label, values)
    session.flush()
    return label


def _set_estimate(label: Label, values: dict[str, float]) -> None:
    label.flow, label.weight, label.time = values["flow"], values["weight"], values["time"]
    label.updated_at = utcnow()


def training_labels(session: Session, *, include_estimates: bool = False) -> list[Label]:
    """First ratings by experts (no hidden repeats), optionally with machine estimates."""
    sources = ("expert", "estimate") if include_estimates else ("expert",)
    query = (
        select(Label)
        .where(Label.source.in_(sources), Label.is_repeat.is_(False))
        .order_by(Label.id)
    )
    return list(session.scalars(query).all())
