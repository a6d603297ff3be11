"""Project labelling settings (one row) and Effort anchors."""

from __future__ import annotations

from typing import Any

from sqlalchemy import select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from app import access
from app.errors import InvalidInput, NotFound
from app.tables.blends import Blend
from app.tables.fragments import Fragment
from app.tables.labels import item_key
from app.tables.project import PROJECT_ROW_ID, Anchor, ProjectSettings
from app.tables.users import User

POLES_BY_FACTOR = {
    "flow": ("bound", "free"),
    "weight": ("strong", "light"),
    "time": ("sudden", "sustained"),
}
SETTING_FIELDS = ("show_estimates", "show_anchors", "labels_per_item", "repeat_share")


def get_project_settings(session: Session) -> ProjectSettings:
    """The settings row, created with defaults on first use."""
    row = session.get(ProjectSettings, PROJECT_ROW_ID)
    if row is not None:
        return row
    row = ProjectSettings(id=PROJECT_ROW_ID)
    session.add(row)
    try:
        session.commit()
    except IntegrityError:  # another request created it first
        session.rollback()
        row = session.get(ProjectSettings, PROJECT_ROW_ID)
        if row is None:  # pragma: no cover - the row vanished again
            raise
    return row


def update_project_settings(session: Session, changes: dict[str, Any]) -> ProjectSettings:
    """Apply a partial update (keys of ``SETTING_FIELDS``) and commit."""
    unknown = set(changes) - set(SETTING_FIELDS)
    if unknown:
        raise InvalidInput(f"unknown project settings: {', '.join(sorted(unknown))}")
    if "labels_per_item" in changes and int(changes["labels_per_item"]) < 1:
        raise InvalidInput("labels_per_item must be at least 1")
    if "repeat_share" in changes and not 0.0 <= float(changes["repeat_share"]) <= 1.0:
        raise InvalidInput("repeat_share must be in [0, 1]")
    row = session.get(ProjectSettings, PROJECT_ROW_ID, with_for_update=True)
    if row is None:
        row = get_project_settings(session)
    for key, value in changes.items():
        setattr(row, key, value)
    session.commit()
    return row


def check_item_exists(session: Session, item_type: str, item_id: int) -> None:
    """:class:`NotFound` unless the fragment or blend exists."""
    model = {"fragment": Fragment, "blend": Blend}.get(item_type)
    if model is None:
        raise InvalidInput(f"item_type must be 'fragment' or 'blend', got {item_type!r}")
    if session.get(model, item_id) is None:
        raise NotFound(f"{item_type} {item_id} does not exist")


def list_anchors(session: Session, user: User) -> list[Anchor]:
    """The anchors ``user`` sees (:func:`app.access.anchors_shown_to`): all, or none while
    the project hides them from non-admins."""
    if not access.anchors_shown_to(session, user):
        return []
    return list(session.scalars(select(Anchor).order_by(Anchor.factor, Anchor.pole)).all())


def set_anchor(session: Session, factor: str, pole: str, item_type: str, item_id: int) -> Anchor:
    """Make an item the anchor of one pole of one factor (replacing any previous one)."""
    poles = POLES_BY_FACTOR.get(factor)
    if poles is None:
        raise InvalidInput(f"factor must be one of {', '.join(POLES_BY_FACTOR)}, got {factor!r}")
    if pole not in poles:
        raise InvalidInput(f"the poles of {factor} are {' and '.join(poles)}, got {pole!r}")
    check_item_exists(session, item_type, item_id)
    anchor = session.scalar(
        select(Anchor).where(Anchor.factor == factor, Anchor.pole == pole).with_for_update()
    )
    if anchor is None:
        anchor = Anchor(factor=factor, pole=pole)
        session.add(anchor)
    anchor.item_key = item_key(item_type, item_id)
    anchor.fragment_id = item_id if item_type == "fragment" else None
    anchor.blend_id = item_id if item_type == "blend" else None
    session.commit()
    return anchor


def motion_url(item_type: str, item_id: int) -> str:
    """Where the viewer fetches an item's motion."""
    return f"/api/v1/{item_type}s/{item_id}/motion"
