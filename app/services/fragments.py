"""Fragments: frame ranges of takes, with an action name, a content cluster and an estimate."""

from __future__ import annotations

from collections.abc import Sequence

from sqlalchemy import func, or_, select
from sqlalchemy.orm import Session

from app import access
from app.errors import Conflict, InvalidInput, NotFound
from app.motion.skeleton import Motion
from app.services.skeletons import motion_from_npz
from app.services.takes import get_take
from app.tables.blends import Blend
from app.tables.fragments import Fragment
from app.tables.takes import Take
from app.tables.users import User


def create_fragment(
    session: Session,
    take_id: int,
    *,
    action: str,
    start: int | None = None,
    end: int | None = None,
    whole: bool = False,
) -> Fragment:
    """Define frames ``[start, end)`` of a take (or the whole take) as a fragment, with its
    machine Effort estimate (both in one commit)."""
    take = get_take(session, take_id)
    if not action.strip():
        raise InvalidInput("action must not be empty")
    if whole:
        if start is not None or end is not None:
            raise InvalidInput("give either whole=true or start and end, not both")
        start, end = 0, take.n_frames
    if start is None or end is None:
        raise InvalidInput("start and end are required unless whole=true")
    return create_fragments(session, take_id, action=action, ranges=[(start, end)])[0]


def create_fragments(
    session: Session, take_id: int, *, action: str, ranges: Sequence[tuple[int, int]]
) -> list[Fragment]:
    """Define frame ranges ``[start, end)`` of a take as fragments named ``action``, each
    with its machine Effort estimate, all in one commit (nothing is written when one range
    is invalid)."""
    # imported here: estimates reads item motions through motion_views, which imports us
    from app.services.estimates import store_motion_estimates

    take = get_take(session, take_id)
    action = action.strip()
    if not action:
        raise InvalidInput("action must not be empty")
    if not ranges:
        raise InvalidInput("give at least one frame range")
    for start, end in ranges:
        if not 0 <= start < end <= take.n_frames:
            raise InvalidInput(
                f"frame range [{start}, {end}) is not inside take {take.id} "
                f"(0 <= start < end <= {take.n_frames})"
            )
    fragments = [Fragment(take_id=take.id, start=s, end=e, action=action) for s, e in ranges]
    session.add_all(fragments)
    session.flush()
    motion = motion_from_npz(take.motion_npz)
    store_motion_estimates(
        session,
        [("fragment", f.id) for f in fragments],
        [motion.slice(f.start, f.end) for f in fragments],
    )
    session.commit()
    return fragments


def get_fragment(session: Session, fragment_id: int) -> Fragment:
    """The fragment (no access check: tasks, admin-only routes) or :class:`NotFound`."""
    fragment = session.get(Fragment, fragment_id)
    if fragment is None:
        raise NotFound(f"fragment {fragment_id} does not exist")
    return fragment


def get_readable_fragment(session: Session, fragment_id: int, user: User) -> Fragment:
    """The fragment if ``user`` may read it (:func:`app.access.can_read_fragment`), else
    :class:`NotFound`, as if it did not exist."""
    fragment = session.get(Fragment, fragment_id)
    access.require(
        fragment is not None and access.can_read_fragment(session, user, fragment),
        f"fragment {fragment_id} does not exist",
    )
    return fragment


def list_fragments(
    session: Session,
    *,
    take_id: int | None = None,
    action: str | None = None,
    cluster: int | None = None,
    limit: int = 50,
    offset: int = 0,
    user: User,
) -> tuple[list[Fragment], int]:
    """Fragments by id, filtered; only those ``user`` may read
    (:func:`app.access.fragment_filter`)."""
    query = select(Fragment).where(access.fragment_filter(user))
    if take_id is not None:
        query = query.where(Fragment.take_id == take_id)
    if action is not None:
        query = query.where(Fragment.action == action)
    if cluster is not None:
        query = query.where(Fragment.cluster == cluster)
    total = session.scalar(select(func.count()).select_from(query.subquery())) or 0
    items = session.scalars(query.order_by(Fragment.id).limit(limit).offset(offset)).all()
    return list(items), int(total)


def delete_fragment(session: Session, fragment_id: int) -> None:
    """Delete a fragment (with its labels); :class:`Conflict` while blends use it."""
    fragment = get_fragment(session, fragment_id)
    used = session.scalar(
        select(func.count())
        .select_from(Blend)
        .where(or_(Blend.fragment_i_id == fragment.id, Blend.fragment_j_id == fragment.id))
    )
    if used:
        raise Conflict(
            f"fragment {fragment.id} is used by {used} blend(s); delete them first",
            code="fragment_in_use",
        )
    session.delete(fragment)
    session.commit()


def load_fragment_motion(session: Session, fragment_id: int) -> Motion:
    """The fragment's frames, sliced from its take's motion."""
    fragment = get_fragment(session, fragment_id)
    take = get_take(session, fragment.take_id)
    return motion_from_npz(take.motion_npz).slice(fragment.start, fragment.end)


def load_fragment_motions(session: Session, fragment_ids: Sequence[int]) -> list[Motion]:
    """The frames of each of ``fragment_ids`` (in that order), as :func:`load_fragment_motion`
    gives them, each take read and decoded once however many of the fragments it holds;
    :class:`NotFound` for a missing one."""
    ids = [int(i) for i in fragment_ids]
    rows = {
        r.id: r for r in session.execute(
            select(Fragment.id, Fragment.take_id, Fragment.start, Fragment.end)
            .where(Fragment.id.in_(ids))
        )
    }
    missing = [i for i in ids if i not in rows]
    if missing:
        raise NotFound(f"fragment {missing[0]} does not exist")
    take_ids = sorted({r.take_id for r in rows.values()})
    takes = {
        take_id: motion_from_npz(data) for take_id, data in session.execute(
            select(Take.id, Take.motion_npz).where(Take.id.in_(take_ids))
        )
    }
    return [takes[rows[i].take_id].slice(rows[i].start, rows[i].end) for i in ids]
