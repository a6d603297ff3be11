"""Style models: train (job), list, inspect, activate, and the Figure 1 curve."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query, status

from app.api.deps import AdminUser, ClientUser, IdempotencyKey, IdPath, PageDep, SessionDep
from app.api.routing import AppRoute
from app.schemas.common import ERROR_RESPONSES, DbId
from app.schemas.jobs import JobRead
from app.schemas.models import CurveRead, ModelKind, ModelList, ModelRead, TrainRequest
from app.services import trained_models as models_service
from app.services import training as training_service

router = APIRouter(
    prefix="/models", tags=["models"], responses=ERROR_RESPONSES, route_class=AppRoute
)


@router.post("/train", response_model=JobRead, status_code=status.HTTP_202_ACCEPTED)
def train_model(
    body: TrainRequest, session: SessionDep, admin: AdminUser,
    idempotency_key: IdempotencyKey = None,
):
    return training_service.enqueue_training(
        session, kind=body.kind, created_by_id=admin.id, idempotency_key=idempotency_key
    )


@router.get("", response_model=ModelList)
def list_models(
    session: SessionDep,
    _user: ClientUser,
    page: PageDep,
    kind: Annotated[ModelKind | None, Query()] = None,
    active: Annotated[bool | None, Query()] = None,
):
    items, total = models_service.list_models(
        session, kind=kind, active=active, limit=page.limit, offset=page.offset
    )
    return {"items": items, "total": total}


@router.get("/{model_id}", response_model=ModelRead)
def get_model(model_id: IdPath, session: SessionDep, _user: ClientUser):
    return models_service.get_model(session, model_id)


@router.post("/{model_id}/activate", response_model=ModelRead)
def activate_model(model_id: IdPath, session: SessionDep, _admin: AdminUser):
    return models_service.activate_model(session, model_id)


@router.get("/{model_id}/curve", response_model=CurveRead)
def model_curve(
    model_id: IdPath,
    session: SessionDep,
    _user: ClientUser,
    fragment_i: Annotated[DbId, Query()],
    fragment_j: Annotated[DbId, Query()],
    points: Annotated[int, Query(ge=2, le=models_service.MAX_CURVE_POINTS)] = 31,
):
    return models_service.model_curve(session, model_id, fragment_i, fragment_j, points)
