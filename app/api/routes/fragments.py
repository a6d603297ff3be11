"""Fragments: list, read, motion, BVH, delete."""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, Query, Response, status

from app.api.deps import AdminUser, ClientUser, CurrentUser, IdPath, PageDep, SessionDep
from app.api.downloads import attachment_headers
from app.api.routing import AppRoute
from app.schemas.common import ERROR_RESPONSES, DbId
from app.schemas.fragments import FragmentList, FragmentRead
from app.schemas.takes import MotionView
from app.services import fragments as fragments_service
from app.services.estimates import with_estimates
from app.services.motion_views import item_bvh, item_motion_view

router = APIRouter(
    prefix="/fragments", tags=["fragments"], responses=ERROR_RESPONSES, route_class=AppRoute
)


@router.get("", response_model=FragmentList)
def list_fragments(
    session: SessionDep,
    user: ClientUser,
    page: PageDep,
    take_id: Annotated[DbId | None, Query()] = None,
    action: Annotated[str | None, Query(max_length=128)] = None,
    cluster: Annotated[int | None, Query(ge=-1, le=2**31 - 1)] = None,
):
    items, total = fragments_service.list_fragments(
        session, take_id=take_id, action=action, cluster=cluster,
        limit=page.limit, offset=page.offset, user=user,
    )
    return {"items": with_estimates(session, user, "fragment", items, FragmentRead), "total": total}


@router.get("/{fragment_id}", response_model=FragmentRead)
def get_fragment(fragment_id: IdPath, session: SessionDep, user: ClientUser):
    fragment = fragments_service.get_readable_fragment(session, fragment_id, user)
    return with_estimates(session, user, "fragment", [fragment], FragmentRead)[0]


@router.get(
    "/{fragment_id}/motion", response_model=MotionView, response_model_exclude_none=True
)
def get_fragment_motion(
    fragment_id: IdPath,
    session: SessionDep,
    user: CurrentUser,
    format: Annotated[Literal["json"], Query(description="only compact JSON so far")] = "json",
):
    return item_motion_view(session, "fragment", fragment_id, user)


@router.get(
    "/{fragment_id}/bvh",
    response_class=Response,
    responses={200: {"content": {"text/plain": {}}, "description": "the fragment as BVH"}},
)
def get_fragment_bvh(fragment_id: IdPath, session: SessionDep, user: CurrentUser) -> Response:
    text = item_bvh(session, "fragment", fragment_id, user)
    return Response(
        content=text,
        media_type="text/plain",
        headers=attachment_headers(f"fragment-{fragment_id}.bvh"),
    )


@router.delete("/{fragment_id}", status_code=status.HTTP_204_NO_CONTENT)
def delete_fragment(fragment_id: IdPath, session: SessionDep, _admin: AdminUser) -> Response:
    fragments_service.delete_fragment(session, fragment_id)
    return Response(status_code=status.HTTP_204_NO_CONTENT)
