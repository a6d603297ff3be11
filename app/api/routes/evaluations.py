"""Evaluations (Table 1): run (job), list, read, chart."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query, Response, status

from app.api.deps import AdminUser, ClientUser, IdempotencyKey, IdPath, PageDep, SessionDep
from app.api.routing import AppRoute
from app.schemas.common import ERROR_RESPONSES
from app.schemas.evaluations import EvaluationCreate, EvaluationList, EvaluationRead
from app.schemas.jobs import JobRead
from app.services import evaluations as evaluations_service

router = APIRouter(
    prefix="/evaluations", tags=["evaluations"], responses=ERROR_RESPONSES, route_class=AppRoute
)


@router.post("", response_model=JobRead, status_code=status.HTTP_202_ACCEPTED)
def run_evaluation(
    body: EvaluationCreate, session: SessionDep, admin: AdminUser,
    idempotency_key: IdempotencyKey = None,
):
    return evaluations_service.enqueue_evaluation(
        session, **body.model_dump(), created_by_id=admin.id, idempotency_key=idempotency_key
    )


@router.get("", response_model=EvaluationList)
def list_evaluations(
    session: SessionDep,
    _user: ClientUser,
    page: PageDep,
    status_: Annotated[str | None, Query(alias="status", max_length=16)] = None,
):
    return evaluations_service.list_evaluations(
        session, status=status_, limit=page.limit, offset=page.offset
    )


@router.get("/{evaluation_id}", response_model=EvaluationRead)
def get_evaluation(evaluation_id: IdPath, session: SessionDep, _user: ClientUser):
    return evaluations_service.get_evaluation(session, evaluation_id)


@router.get(
    "/{evaluation_id}/chart.png",
    response_class=Response,
    responses={200: {"content": {"image/png": {}}, "description": "the Table 1 bar chart"}},
)
def get_chart(evaluation_id: IdPath, session: SessionDep, _user: ClientUser) -> Response:
    return Response(
        content=evaluations_service.evaluation_chart(session, evaluation_id),
        media_type="image/png",
    )
