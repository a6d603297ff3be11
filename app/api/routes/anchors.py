"""Effort anchors: example items for the poles of each factor."""

from __future__ import annotations

from fastapi import APIRouter

from app.api.deps import AdminUser, CurrentUser, SessionDep
from app.api.routing import AppRoute
from app.schemas.common import ERROR_RESPONSES
from app.schemas.project import AnchorList, AnchorRead, AnchorSet
from app.services import project as project_service

router = APIRouter(
    prefix="/anchors", tags=["anchors"], responses=ERROR_RESPONSES, route_class=AppRoute
)


def _read(anchor) -> AnchorRead:
    return AnchorRead(
        factor=anchor.factor,
        pole=anchor.pole,
        item_type=anchor.item_type,
        item_id=anchor.item_id,
        motion_url=project_service.motion_url(anchor.item_type, anchor.item_id),
    )


@router.get("", response_model=AnchorList)
def list_anchors(session: SessionDep, user: CurrentUser):
    """All anchors; non-admins get none while the project hides anchors."""
    return AnchorList(items=[_read(a) for a in project_service.list_anchors(session, user)])


@router.put("", response_model=AnchorRead)
def set_anchor(body: AnchorSet, session: SessionDep, _admin: AdminUser):
    anchor = project_service.set_anchor(
        session, body.factor, body.pole, body.item_type, body.item_id
    )
    return _read(anchor)
