"""Labelling: the next item for an expert, submitting and revising labels, progress.

Rules
-----
- Blind: the next item names only ``item_type`` and ``item_id``; no alpha, no source
  fragments, and an estimate only when asked for *and* the project shows estimates.
- Items are fragments and blends that are not flagged. An expert first gets items that
  still need experts (fewer than ``labels_per_item`` labels, counting items other experts
  hold, for up to ``ASSIGNMENT_HOLD_S``), the most advanced first so items complete; then
  any item they have not labelled. Ties are broken by a per-expert hash so experts spread.
- With probability ``repeat_share`` (seeded per expert and label count, so reproducible)
  the next item is a hidden repeat of an item the expert labelled earlier (not among their
  last few). Its submission is stored as the repeat rating (``is_repeat``) for test-retest
  and never replaces the first rating.
- The item handed out stays the expert's open assignment until they submit it, so asking
  again returns the same item.
- Each expert writes only their own rows; a resubmission revises the row under a row lock,
  and a concurrent double insert by the same expert turns into a revision. No update is
  lost. Every submission, revision and deletion is appended to ``label_events``.
"""

from __future__ import annotations

import hashlib
import random
from dataclasses import dataclass, field
from datetime import UTC, datetime, timedelta
from typing import Any

from sqlalchemy import and_, func, literal, or_, select, union_all
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from app.errors import Forbidden, InvalidInput, NotFound
from app.models.base import utcnow
from app.models.blends import Blend
from app.models.fragments import Fragment
from app.models.labels import (
    EFFORT_MAX,
    EFFORT_MIN,
    FACTORS,
    Label,
    LabelAssignment,
    LabelEvent,
    item_key,
    parse_item_key,
)
from app.models.users import User
from app.services.project import check_item_exists, get_project_settings, motion_url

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
        if not EFFORT_MIN <= v <= EFFORT_MAX:
            raise InvalidInput(f"{factor} must be in [{EFFORT_MIN:g}, {EFFORT_MAX:g}], got {v}")
        out[factor] = v
    return out


def _item_columns(item_type: str, item_id: int) -> dict[str, Any]:
    return {
        "item_key": item_key(item_type, item_id),
        "fragment_id": item_id if item_type == "fragment" else None,
        "blend_id": item_id if item_type == "blend" else None,
    }


# --- the item universe ------------------------------------------------------------------


def labelable_items(session: Session) -> dict[str, int | None]:
    """``{item_key: content cluster or None}`` for every fragment and unflagged blend
    (a blend's cluster is its first fragment's)."""
    fragments = select(literal("f").label("kind"), Fragment.id, Fragment.cluster)
    blends = (
        select(literal("b").label("kind"), Blend.id, Fragment.cluster)
        .join(Fragment, Fragment.id == Blend.fragment_i_id)
        .where(Blend.flagged.is_(False))
    )
    rows = session.execute(union_all(fragments, blends)).all()
    return {f"{kind}:{number}": cluster for kind, number, cluster in rows}


def _expert_label_counts(session: Session) -> dict[str, int]:
    """Experts' first ratings per item (only needed when a fresh item is chosen)."""
    rows = session.execute(
        select(Label.item_key, func.count())
        .where(Label.source == "expert", Label.is_repeat.is_(False))
        .group_by(Label.item_key)
    )
    return {key: int(n) for key, n in rows}


def _own_labelled_keys(session: Session, user_id: int) -> list[str]:
    """The expert's labelled items, oldest first (uses the annotator index)."""
    rows = session.scalars(
        select(Label.item_key)
        .where(
            Label.annotator_id == user_id,
            Label.source == "expert",
            Label.is_repeat.is_(False),
        )
        .order_by(Label.id)
    )
    return list(rows)


@dataclass
class _Assignments:
    open_id: int | None = None
    open_key: str | None = None
    open_is_repeat: bool = False
    held_by_others: dict[str, int] = field(default_factory=dict)
    repeated: set[str] = field(default_factory=set)


def _assignment_state(session: Session, user_id: int) -> _Assignments:
    """One query over the open assignments and the expert's repeats."""
    since = utcnow() - timedelta(seconds=ASSIGNMENT_HOLD_S)
    rows = session.execute(
        select(
            LabelAssignment.id,
            LabelAssignment.annotator_id,
            LabelAssignment.item_key,
            LabelAssignment.is_repeat,
            LabelAssignment.completed_at,
            LabelAssignment.created_at,
        ).where(
            or_(
                LabelAssignment.completed_at.is_(None),
                and_(
                    LabelAssignment.annotator_id == user_id,
                    LabelAssignment.is_repeat.is_(True),
                ),
            )
        )
    ).all()
    state = _Assignments()
    for aid, annotator, key, is_repeat, completed, created in rows:
        if annotator == user_id:
            if is_repeat:
                state.repeated.add(key)
            if completed is None and (state.open_id is None or aid > state.open_id):
                state.open_id, state.open_key, state.open_is_repeat = aid, key, is_repeat
        elif completed is None and not is_repeat and _as_utc(created) >= since:
            state.held_by_others[key] = state.held_by_others.get(key, 0) + 1
    return state


def _as_utc(value: datetime) -> datetime:
    return value if value.tzinfo is not None else value.replace(tzinfo=UTC)


def _held_by_others(session: Session, user_id: int) -> dict[str, int]:
    return _assignment_state(session, user_id).held_by_others


def _spread(user_id: int, key: str) -> int:
    digest = hashlib.blake2b(f"{user_id}|{key}".encode(), digest_size=8).digest()
    return int.from_bytes(digest, "big")


def progress_for(
    session: Session,
    user_id: int,
    items: dict[str, int | None],
    own_keys: set[str] | None = None,
) -> Progress:
    """How many items the expert has labelled, overall and per content cluster."""
    if own_keys is None:
        own_keys = set(_own_labelled_keys(session, user_id))
    own = own_keys & set(items)
    per_cluster: dict[int, list[int]] = {}
    for key, cluster in items.items():
        if cluster is None:
            continue
        counts = per_cluster.setdefault(int(cluster), [0, 0])
        counts[1] += 1
        counts[0] += key in own
    clusters = [ClusterProgress(c, n[0], n[1]) for c, n in sorted(per_cluster.items())]
    return Progress(labelled=len(own), total=len(items), clusters=clusters)


def _choose_repeat(
    user_id: int, own: list[str], repeated: set[str], items: dict[str, int | None], share: float
) -> str | None:
    if share <= 0 or not own:
        return None
    rng = random.Random(f"repeat|{user_id}|{len(own)}|{len(repeated)}")
    if rng.random() >= share:
        return None
    candidates = [k for k in own[:-RECENT_EXCLUDED_FROM_REPEATS] if k not in repeated]
    candidates = [k for k in candidates if k in items]
    if not candidates:
        return None
    return rng.choice(candidates)


def _choose_fresh(
    user_id: int,
    own: set[str],
    items: dict[str, int | None],
    counts: dict[str, int],
    held: dict[str, int],
    labels_per_item: int,
) -> str | None:
    best_rank, tied = None, []
    for key in items:
        if key in own:
            continue
        taken = counts.get(key, 0) + held.get(key, 0)
        # items still needing experts first, the most advanced of them first; then the
        # least labelled
        rank = (0, -taken) if taken < labels_per_item else (1, taken)
        if best_rank is None or rank < best_rank:
            best_rank, tied = rank, [key]
        elif rank == best_rank:
            tied.append(key)
    if not tied:
        return None
    # a per-expert position among the tied items spreads experts without hashing each
    return tied[_spread(user_id, "tie") % len(tied)]


def get_estimate(session: Session, item_type: str, item_id: int) -> dict[str, float] | None:
    """The stored machine estimate (``source = 'estimate'``) of an item, if any."""
    label = session.scalar(
        select(Label)
        .where(Label.item_key == item_key(item_type, item_id), Label.source == "estimate")
        .order_by(Label.updated_at.desc(), Label.id.desc())
        .limit(1)
    )
    if label is None:
        return None
    return {"flow": label.flow, "weight": label.weight, "time": label.time}


def next_item(session: Session, user: User, *, with_estimate: bool = False) -> NextItem | None:
    """The item the expert should label next (see the module rules); None when done."""
    project = get_project_settings(session)
    items = labelable_items(session)
    own_list = _own_labelled_keys(session, user.id)
    state = _assignment_state(session, user.id)
    key = state.open_key
    if key is not None and key not in items:
        stale = session.get(LabelAssignment, state.open_id)
        if stale is not None:
            stale.completed_at = utcnow()  # its item was deleted or flagged
        key = None
    if key is None:
        key = _choose_repeat(user.id, own_list, state.repeated, items, project.repeat_share)
        is_repeat = key is not None
        if key is None:
            key = _choose_fresh(
                user.id, set(own_list), items, _expert_label_counts(session),
                state.held_by_others, project.labels_per_item,
            )
        if key is None:
            session.commit()
            return None
        kind, number = parse_item_key(key)
        session.add(
            LabelAssignment(
                annotator_id=user.id, is_repeat=is_repeat, **_item_columns(kind, number)
            )
        )
    if session.new or session.dirty:
        session.commit()
    kind, number = parse_item_key(key)
    estimate = None
    if with_estimate and project.show_estimates:
        estimate = get_estimate(session, kind, number)
    return NextItem(
        item_type=kind,
        item_id=number,
        motion_url=motion_url(kind, number),
        estimate=estimate,
        progress=progress_for(session, user.id, items, set(own_list)),
    )


# --- submitting -------------------------------------------------------------------------


def _event(label: Label, kind: str, user_id: int | None) -> LabelEvent:
    return LabelEvent(
        label_id=label.id,
        annotator_id=user_id,
        item_key=label.item_key,
        fragment_id=label.fragment_id,
        blend_id=label.blend_id,
        kind=kind,
        flow=label.flow,
        weight=label.weight,
        time=label.time,
        source=label.source,
        is_repeat=label.is_repeat,
        time_spent_s=label.time_spent_s,
    )


def _find_own(
    session: Session, user_id: int, key: str, *, is_repeat: bool, lock: bool
) -> Label | None:
    query = select(Label).where(
        Label.annotator_id == user_id,
        Label.item_key == key,
        Label.source == "expert",
        Label.is_repeat.is_(is_repeat),
    )
    if lock:
        query = query.with_for_update()
    return session.scalar(query)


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
    check_item_exists(session, item_type, item_id)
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
    open_rows = session.scalars(
        select(LabelAssignment).where(
            LabelAssignment.annotator_id == user_id,
            LabelAssignment.item_key == key,
            LabelAssignment.completed_at.is_(None),
        )
    ).all()
    is_repeat = any(a.is_repeat for a in open_rows) and (
        _find_own(session, user_id, key, is_repeat=False, lock=False) is not None
    )
    now = utcnow()
    label = _find_own(session, user_id, key, is_repeat=is_repeat, lock=True)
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
    for a in open_rows:
        a.completed_at = now
    session.flush()
    kind = "repeat" if is_repeat else ("submit" if created else "revise")
    session.add(_event(label, kind, user_id))
    session.commit()
    return label, created


def get_label(session: Session, label_id: int) -> Label:
    label = session.get(Label, label_id)
    if label is None:
        raise NotFound(f"label {label_id} does not exist")
    return label


def _owned(session: Session, user: User, label_id: int, *, lock: bool = False) -> Label:
    label = session.get(Label, label_id, with_for_update=lock)
    if label is None:
        raise NotFound(f"label {label_id} does not exist")
    if user.role != "admin" and label.annotator_id != user.id:
        raise Forbidden(f"label {label_id} belongs to another annotator")
    return label


def update_label(session: Session, user: User, label_id: int, values: dict[str, float]) -> Label:
    """Revise one's own label (admins may revise any)."""
    values = _check_values(values)
    label = _owned(session, user, label_id, lock=True)
    label.flow, label.weight, label.time = values["flow"], values["weight"], values["time"]
    label.updated_at = utcnow()
    session.add(_event(label, "revise", user.id))
    session.commit()
    return label


def delete_label(session: Session, user: User, label_id: int) -> None:
    """Undo one's own label (admins may delete any); the history keeps a ``delete`` event."""
    label = _owned(session, user, label_id, lock=True)
    event = _event(label, "delete", user.id)
    event.label_id = None
    session.add(event)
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
    """Labels visible to ``user``: experts see only their own, admins everything."""
    query = select(Label)
    if user.role != "admin":
        if annotator_id is not None and annotator_id != user.id:
            raise Forbidden("experts can read only their own labels")
        annotator_id = user.id
        include_repeats = False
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
    """Store (or replace) the machine estimate of an item. Adds and flushes only."""
    values = _check_values(values)
    key = item_key(item_type, item_id)
    label = session.scalar(
        select(Label).where(Label.item_key == key, Label.source == "estimate").limit(1)
    )
    if label is None:
        label = Label(annotator_id=None, source="estimate", **_item_columns(item_type, item_id))
        session.add(label)
    label.flow, label.weight, label.time = values["flow"], values["weight"], values["time"]
    label.updated_at = utcnow()
    session.flush()
    return label


def training_labels(session: Session, *, include_estimates: bool = False) -> list[Label]:
    """First ratings by experts (no hidden repeats), optionally with machine estimates."""
    sources = ("expert", "estimate") if include_estimates else ("expert",)
    query = (
        select(Label)
        .where(Label.source.in_(sources), Label.is_repeat.is_(False))
        .order_by(Label.id)
    )
    return list(session.scalars(query).all())
