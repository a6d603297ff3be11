"""Library import: an admin queues the import of every BVH file below a directory under the
configured library root (a job; progress and result through ``/jobs/{id}``)."""

from __future__ import annotations

from fastapi import APIRouter, status

from app.api.deps import AdminUser, IdempotencyKey, SessionDep, SettingsDep
from app.api.routing import AppRoute
from app.schemas.common import ERROR_RESPONSES
from app.schemas.jobs import JobRead
from app.schemas.library import LibraryImportCreate
from app.services import library as library_service

router = APIRouter(
    prefix="/library", tags=["library"], responses=ERROR_RESPONSES, route_class=AppRoute
)


@router.post("/imports", response_model=JobRead, status_code=status.HTTP_202_ACCEPTED)
def import_library(
    body: LibraryImportCreate,
    session: SessionDep,
    settings: SettingsDep,
    admin: AdminUser,
    idempotency_key: IdempotencyKey = None,
):
    """Queue the import (job ``library.import``) of every ``*.bvh`` below ``directory``;
    ``GET /jobs/{id}`` shows its progress (files done of the total) and, once it has
    succeeded, its ``result``: counts, skeleton groups, actions and the files that failed."""
    return library_service.enqueue_library_import(
        session, library_root=settings.library_root, directory=body.directory,
        action_regex=body.action_regex, actions_csv=body.actions_csv,
        created_by_id=admin.id, idempotency_key=idempotency_key,
    )
