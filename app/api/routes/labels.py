"""Labelling: next item, submit/revise/undo, list, agreement."""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, Header, Query, Response, status

from app.api.deps import (
    EXPERT_ROLES,
    AdminUser,
    CurrentUser,
    ExpertUser,
    IdPath,
    PageDep,
    SessionDep,
    Token,
    authenticate_here,
)
from app.api.routing import AppRoute
from app.schemas.common import ERROR_RESPONSES, DbId, ItemType
from app.schemas.labels import (
    AgreementRead,
    LabelCreate,
    LabelList,
    LabelRead,
    LabelUpdate,
    NextItemRead,
    SkipCreate,
)
from app.services import agreement as agreement_service
from app.services import handout as handout_service
from app.services import labels as labels_service

router = APIRouter(
    prefix="/labels", tags=["labels"], responses=ERROR_RESPONSES, route_class=AppRoute
)


@router.get(
    "/next",
    response_model=NextItemRead,
    responses={204: {"description": "nothing left to label"}},
)
def next_item(
    session: SessionDep,
    token: Token,
    with_estimate: Annotated[bool, Query(description="include the machine estimate")] = False,
):
    """Experts and admins. The next item to label (hidden repeats included), 204 when
    none is left."""
    user = authenticate_here(session, token, EXPERT_ROLES)  # hot path: no extra hand-off
    found = handout_service.next_item(session, user, with_estimate=with_estimate)
    if found is None:
        return Response(status_code=status.HTTP_204_NO_CONTENT)
    return {
        "item": {"item_type": found.item_type, "item_id": found.item_id},
        "motion_url": found.motion_url,
        "estimate": found.estimate,
        "progress": found.progress,
    }


@router.post(
    "/skip",
    status_code=status.HTTP_204_NO_CONTENT,
    responses={409: {"description": "the item is not currently assigned to the caller"}},
)
def skip_item(body: SkipCreate, session: SessionDep, user: ExpertUser) -> Response:
    handout_service.skip_item(session, user, body.item_type, body.item_id)
    return Response(status_code=status.HTTP_204_NO_CONTENT)


@router.post(
    "",
    response_model=LabelRead,
    status_code=status.HTTP_201_CREATED,
    responses={200: {"model": LabelRead, "description": "an earlier label was revised"}},
)
def submit_label(body: LabelCreate, response: Response, session: SessionDep, token: Token):
    """Experts and admins. Rate an item (201), or revise one's rating of it (200)."""
    user = authenticate_here(session, token, EXPERT_ROLES)  # hot path: no extra hand-off
    label, created = labels_service.submit_label(
        session,
        user,
        body.item_type,
        body.item_id,
        {"flow": body.flow, "weight": body.weight, "time": body.time},
        time_spent_s=body.time_spent_s,
    )
    if not created:
        response.status_code = status.HTTP_200_OK
    return label


@router.get("", response_model=LabelList)
def list_labels(
    session: SessionDep,
    user: CurrentUser,
    page: PageDep,
    item_type: Annotated[ItemType | None, Query()] = None,
    item_id: Annotated[DbId | None, Query()] = None,
    annotator_id: Annotated[DbId | None, Query()] = None,
    source: Annotated[Literal["expert", "estimate"] | None, Query()] = None,
    include_repeats: Annotated[
        bool, Query(description="admins: also the hidden repeat ratings")
    ] = False,
):
    items, total = labels_service.list_labels(
        session,
        user,
        item_type=item_type,
        item_id=item_id,
        annotator_id=annotator_id,
        source=source,
        include_repeats=include_repeats,
        limit=page.limit,
        offset=page.offset,
    )
    return {"items": items, "total": total}


@router.get("/agreement", response_model=AgreementRead)
def agreement(session: SessionDep, _admin: AdminUser):
    return agreement_service.agreement_report(session)


@router.put(
    "/{label_id}",
    response_model=LabelRead,
    responses={409: {"description": "If-Match names an older version than the stored one "
                     "(code version_mismatch)"}},
)
def update_label(
    label_id: IdPath,
    body: LabelUpdate,
    session: SessionDep,
    user: ExpertUser,
    if_match: Annotated[
        str | None,
        Header(description='the label\'s version as last read (3 or "3"); refused if it '
                           "changed since", pattern=r'^(W/)?"?[0-9]{1,9}"?$'),
    ] = None,
):
    version = int(if_match.removeprefix("W/").strip('"')) if if_match is not None else None
    return labels_service.update_label(
        session, user, label_id, body.model_dump(), if_version=version
    )


@router.delete("/{label_id}", status_code=status.HTTP_204_NO_CONTENT)
def delete_label(label_id: IdPath, session: SessionDep, user: ExpertUser) -> Response:
    labels_service.delete_label(session, user, label_id)
    return Response(status_code=status.HTTP_204_NO_CONTENT)
