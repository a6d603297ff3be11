"""Jobs: list, read and cancel (admins see every job, clients their own; app.access)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query

from app.api.deps import ClientUser, IdPath, PageDep, SessionDep
from app.api.routing import AppRoute
from app.schemas.common import ERROR_RESPONSES
from app.schemas.jobs import JobList, JobRead, JobStatus
from app.services import jobs as jobs_service

router = APIRouter(prefix="/jobs", tags=["jobs"], responses=ERROR_RESPONSES, route_class=AppRoute)


@router.get("", response_model=JobList)
def list_jobs(
    session: SessionDep,
    user: ClientUser,
    page: PageDep,
    status: Annotated[JobStatus | None, Query()] = None,
    kind: Annotated[str | None, Query(max_length=64)] = None,
):
    found = jobs_service.list_jobs_for_user(
        session, user, status=status, kind=kind, limit=page.limit, offset=page.offset
    )
    return {"items": found.items, "total": found.total, "total_exact": found.total_exact}


@router.get("/{job_id}", response_model=JobRead)
def get_job(job_id: IdPath, session: SessionDep, user: ClientUser):
    return jobs_service.get_job_for_user(session, job_id, user)


@router.post("/{job_id}/cancel", response_model=JobRead)
def cancel_job(job_id: IdPath, session: SessionDep, user: ClientUser):
    jobs_service.get_job_for_user(session, job_id, user)
    return jobs_service.cancel_job(session, job_id)
