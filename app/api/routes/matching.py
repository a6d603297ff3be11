"""Content matching (job) and the resulting clusters."""

from __future__ import annotations

from fastapi import APIRouter, status

from app.api.deps import AdminUser, ClientUser, IdempotencyKey, PageDep, SessionDep
from app.api.routing import AppRoute
from app.schemas.common import ERROR_RESPONSES
from app.schemas.jobs import JobRead
from app.schemas.matching import ClusterList, MatchingRequest
from app.services import matching as matching_service

router = APIRouter(tags=["matching"], responses=ERROR_RESPONSES, route_class=AppRoute)


@router.post("/matching", response_model=JobRead, status_code=status.HTTP_202_ACCEPTED)
def run_matching(
    body: MatchingRequest,
    session: SessionDep,
    admin: AdminUser,
    idempotency_key: IdempotencyKey = None,
):
    return matching_service.enqueue_matching(
        session, n_clusters=body.n_clusters, created_by_id=admin.id,
        idempotency_key=idempotency_key,
    )


@router.get("/clusters", response_model=ClusterList)
def list_clusters(session: SessionDep, _user: ClientUser, page: PageDep):
    return matching_service.list_clusters(session, limit=page.limit, offset=page.offset)
