"""Blend generation (job), generated blends, their motion and BVH."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query, Response, status

from app.api.deps import (
    AdminUser,
    ExpertUser,
    IdempotencyKey,
    IdPath,
    PageDep,
    SessionDep,
)
from app.api.downloads import attachment_headers
from app.api.routing import AppRoute
from app.schemas.blends import BlendGenerateRequest, BlendList, BlendRead
from app.schemas.common import ERROR_RESPONSES, DbId
from app.schemas.jobs import JobRead
from app.schemas.takes import MotionView
from app.services import blends as blends_service
from app.services.estimates import with_estimates
from app.services.motion_views import item_bvh, item_motion_view

router = APIRouter(
    prefix="/blends", tags=["blends"], responses=ERROR_RESPONSES, route_class=AppRoute
)


@router.post("/generate", response_model=JobRead, status_code=status.HTTP_202_ACCEPTED)
def generate_blends(
    body: BlendGenerateRequest,
    session: SessionDep,
    admin: AdminUser,
    idempotency_key: IdempotencyKey = None,
):
    return blends_service.enqueue_blend_generation(
        session, **body.model_dump(), created_by_id=admin.id, idempotency_key=idempotency_key
    )


@router.get("", response_model=BlendList)
def list_blends(
    session: SessionDep,
    admin: AdminUser,
    page: PageDep,
    fragment_id: Annotated[DbId | None, Query()] = None,
    flagged: Annotated[bool | None, Query()] = None,
):
    items, total = blends_service.list_blends(
        session, fragment_id=fragment_id, flagged=flagged, limit=page.limit, offset=page.offset
    )
    return {"items": with_estimates(session, admin, "blend", items, BlendRead), "total": total}


@router.get("/{blend_id}", response_model=BlendRead)
def get_blend(blend_id: IdPath, session: SessionDep, admin: AdminUser):
    blend = blends_service.get_blend(session, blend_id)
    return with_estimates(session, admin, "blend", [blend], BlendRead)[0]


@router.get("/{blend_id}/motion", response_model=MotionView, response_model_exclude_none=True)
def get_blend_motion(blend_id: IdPath, session: SessionDep, user: ExpertUser):
    return item_motion_view(session, "blend", blend_id, user)


@router.get(
    "/{blend_id}/bvh",
    response_class=Response,
    responses={200: {"content": {"text/plain": {}}, "description": "the blend as BVH"}},
)
def get_blend_bvh(blend_id: IdPath, session: SessionDep, user: ExpertUser) -> Response:
    return Response(
        content=item_bvh(session, "blend", blend_id, user),
        media_type="text/plain",
        headers=attachment_headers(f"blend-{blend_id}.bvh"),
    )
