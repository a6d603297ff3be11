"""Jobs: list, read and cancel (admins see every job, other users their own)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query

from app.api.deps import CurrentUser, IdPath, PageDep, SessionDep
from app.api.routing import AppRoute
from app.schemas.common import ERROR_RESPONSES
from app.schemas.jobs import JobList, JobRead, JobStatus
from app.services import jobs as jobs_service

router = APIRouter(prefix="/jobs", tags=["jobs"], responses=ERROR_RESPONSES, route_class=AppRoute)


@router.get("", response_model=JobList)
def list_jobs(
    session: SessionDep,
    user: CurrentUser,
    page: PageDep,
    status: Annotated[JobStatus | None, Query()] = None,
    kind: Annotated[str | None, Query(max_length=64)] = None,
):
    items, total = jobs_service.list_jobs(
        session,
        status=status,
        kind=kind,
        created_by_id=None if user.role == "admin" else user.id,
        limit=page.limit,
        offset=page.offset,
    )
    return {"items": items, "total": total}


@router.get("/{job_id}", response_model=JobRead)
def get_job(job_id: IdPath, session: SessionDep, user: CurrentUser):
    return jobs_service.get_job_for_user(
        session, job_id, user_id=user.id, is_admin=user.role == "admin"
    )


@router.post("/{job_id}/cancel", response_model=JobRead)
def cancel_job(job_id: IdPath, session: SessionDep, user: CurrentUser):
    jobs_service.get_job_for_user(session, job_id, user_id=user.id, is_admin=user.role == "admin")
    return jobs_service.cancel_job(session, job_id)
