"""Style transfers: submit (job), live preview (no job), list, read, download the result BVH."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query, Request, Response, status

from app.api.deps import ClientUser, IdempotencyKey, IdPath, PageDep, SessionDep, SettingsDep
from app.api.downloads import attachment_headers
from app.api.routing import AppRoute
from app.schemas.common import ERROR_RESPONSES, DbId
from app.schemas.jobs import JobRead
from app.schemas.transfers import (
    TransferCreate,
    TransferCreated,
    TransferList,
    TransferPreview,
    TransferPreviewCreate,
    TransferRead,
)
from app.services import previews as previews_service
from app.services import transfers as transfers_service

router = APIRouter(
    prefix="/transfers", tags=["transfers"], responses=ERROR_RESPONSES, route_class=AppRoute
)


@router.post("", response_model=TransferCreated, status_code=status.HTTP_202_ACCEPTED)
def create_transfer(
    body: TransferCreate, session: SessionDep, user: ClientUser, request: Request,
    response: Response, idempotency_key: IdempotencyKey = None,
):
    """Queue a transfer; the answer's ``transfer.id`` is the id to refer to it by (``Location``
    names ``GET /transfers/{id}``), ``job`` the background job that computes it."""
    data = body.model_dump()
    row, job = transfers_service.create_transfer(
        session, **data, idempotency_key=idempotency_key, user=user
    )
    read = transfers_service.get_transfer(session, row.id, user=user)
    response.headers["Location"] = request.url_for("get_transfer", transfer_id=row.id).path
    return {"transfer": read, "job": JobRead.model_validate(job)}


@router.post("/preview", response_model=TransferPreview, response_model_exclude_none=True)
def preview_transfer(
    body: TransferPreviewCreate, session: SessionDep, user: ClientUser, settings: SettingsDep
):
    """Restyle a short take for one target now (no job, nothing stored); 422 for a take
    longer than ``MOTIONSTYLE_PREVIEW_MAX_SECONDS`` (use ``POST /transfers``)."""
    return previews_service.preview_transfer(
        session, take_id=body.take_id, target=body.target.model_dump(),
        clip_to_reach=body.clip_to_reach, user=user, max_seconds=settings.preview_max_seconds,
    )


@router.get("", response_model=TransferList)
def list_transfers(
    session: SessionDep,
    user: ClientUser,
    page: PageDep,
    take_id: Annotated[DbId | None, Query()] = None,
):
    return transfers_service.list_transfers(
        session, user=user, take_id=take_id,
        limit=page.limit, offset=page.offset,
    )


@router.get("/{transfer_id}", response_model=TransferRead)
def get_transfer(transfer_id: IdPath, session: SessionDep, user: ClientUser):
    return transfers_service.get_transfer(session, transfer_id, user=user)


@router.get(
    "/{transfer_id}/bvh",
    response_class=Response,
    responses={200: {"content": {"text/plain": {}}, "description": "the restyled take"}},
)
def get_transfer_bvh(transfer_id: IdPath, session: SessionDep, user: ClientUser) -> Response:
    filename, data = transfers_service.transfer_bvh(session, transfer_id, user=user)
    return Response(
        content=data,
        media_type="text/plain",
        headers=attachment_headers(filename),
    )
