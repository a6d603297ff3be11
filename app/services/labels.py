"""Labels: storing, revising, undoing and listing ratings, and the machine estimates.

This module owns the rows of ``labels`` and ``label_events``: an expert's rating of an item
(a fragment or a blend), the machine estimate of an item, and the history of every write.
Which item an expert rates next is the hand-out's (:mod:`app.services.handout`, which
walks the order of :mod:`app.services.label_queue`); this module only closes the
assignment a submission answers, and gives it back when a rating is undone. The item
helpers both use (:func:`item_columns`, :func:`check_item`) live here.

Rules
-----
- A submission of an item the expert was handed out as a hidden repeat (and rated before)
  is stored as the repeat rating (``is_repeat``) for test-retest and never replaces the
  first rating.
- Undoing one's own rating (``delete_label``) hands the item back as the open assignment of
  the kind it was handed out as, so a re-rated repeat stays a repeat and Skip skips it.
- Each expert writes only their own rows; a resubmission revises the row under a row lock,
  and a concurrent double insert by the same expert turns into a revision. No update is
  lost, and the row always holds the last acknowledged write: its ``version`` counts
  writes and its ``updated_at`` is read while the write lock is held. Every submission,
  revision and deletion is appended to ``label_events``.
- At most one machine estimate per item (``source = 'estimate'``); the training set reads
  the experts' first ratings, and the estimates only when asked to.
"""

from __future__ import annotations

from typing import Any

from sqlalchemy import DateTime, Integer, String, bindparam, func, insert, select, update
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from app import access
from app.errors import Conflict, InvalidInput, NotFound
from app.style.vocabulary import EFFORT_RANGE, FACTORS
from app.tables.base import utcnow
from app.tables.blends import Blend
from app.tables.fragments import Fragment
from app.tables.labels import Label, LabelAssignment, LabelEvent, item_key, parse_item_key
from app.tables.users import User

_USER = bindparam("user_id", type_=Integer)

# --- the items --------------------------------------------------------------------------


def item_columns(item_type: str, item_id: int) -> dict[str, Any]:
    """The item columns of a label or assignment row: its key and its fragment or blend."""
    return {
        "item_key": item_key(item_type, item_id),
        "fragment_id": item_id if item_type == "fragment" else None,
        "blend_id": item_id if item_type == "blend" else None,
    }


_ITEM_ID = bindparam("item_id", type_=Integer)
_ITEM_KEY = bindparam("key", type_=String)
_ITEM_EXISTS = {
    "fragment": select(Fragment.id).where(Fragment.id == _ITEM_ID),
    "blend": select(Blend.id).where(Blend.id == _ITEM_ID),
}


def check_item(session: Session, item_type: str, item_id: int) -> None:
    """:class:`NotFound` unless the fragment or blend exists (reads only its id)."""
    query = _ITEM_EXISTS.get(item_type)
    if query is None:
        raise InvalidInput(f"item_type must be 'fragment' or 'blend', got {item_type!r}")
    if session.connection().scalar(query, {"item_id": item_id}) is None:
        raise NotFound(f"{item_type} {item_id} does not exist")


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
            **item_columns(item_type, item_id),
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
            **item_columns(kind, number),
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
        label = Label(annotator_id=None, source="estimate", **item_columns(item_type, item_id))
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


def training_labels(session: Session, *, include_estimates: bool = False) -> list[Label]:
    """First ratings by experts (no hidden repeats), optionally with machine estimates."""
    sources = ("expert", "estimate") if include_estimates else ("expert",)
    query = (
        select(Label)
        .where(Label.source.in_(sources), Label.is_repeat.is_(False))
        .order_by(Label.id)
    )
    return list(session.scalars(query).all())
