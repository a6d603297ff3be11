"""Project labelling settings."""

from __future__ import annotations

from fastapi import APIRouter

from app.api.deps import AdminUser, CurrentUser, SessionDep
from app.api.routing import AppRoute
from app.schemas.common import ERROR_RESPONSES
from app.schemas.project import ProjectRead, ProjectUpdate
from app.services import project as project_service

router = APIRouter(
    prefix="/project", tags=["project"], responses=ERROR_RESPONSES, route_class=AppRoute
)


@router.get("", response_model=ProjectRead)
def get_project(session: SessionDep, _user: CurrentUser):
    return project_service.get_project_settings(session)


@router.put("", response_model=ProjectRead)
def update_project(body: ProjectUpdate, session: SessionDep, _admin: AdminUser):
    changes = body.model_dump(exclude_none=True)
    return project_service.update_project_settings(session, changes)
