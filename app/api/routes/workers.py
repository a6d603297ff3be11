"""Workers: who is alive and what they run (admin only)."""

from __future__ import annotations

from fastapi import APIRouter

from app.api.deps import AdminUser, PageDep, SessionDep, SettingsDep
from app.api.routing import AppRoute
from app.schemas.common import ERROR_RESPONSES
from app.schemas.jobs import WorkerList
from app.services import workers as workers_service

router = APIRouter(
    prefix="/workers", tags=["workers"], responses=ERROR_RESPONSES, route_class=AppRoute
)


@router.get("", response_model=WorkerList)
def list_workers(session: SessionDep, settings: SettingsDep, _admin: AdminUser, page: PageDep):
    items, total = workers_service.list_workers(
        session, settings, limit=page.limit, offset=page.offset
    )
    return {"items": items, "total": total}
