"""Dataset export (a job, then a download) and import (a job reading a zip of the DATASET
folder format)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, File, Response, UploadFile, status

from app.api.deps import AdminUser, IdempotencyKey, IdPath, SessionDep, SettingsDep
from app.api.downloads import attachment_headers
from app.api.routes.takes import read_capped
from app.api.routing import AppRoute
from app.schemas.common import ERROR_RESPONSES, ErrorRead
from app.schemas.jobs import JobRead
from app.services import datasets as datasets_service

router = APIRouter(
    prefix="/dataset", tags=["dataset"], responses=ERROR_RESPONSES, route_class=AppRoute
)


@router.post("/export", response_model=JobRead, status_code=status.HTTP_202_ACCEPTED)
def export_dataset(
    session: SessionDep, admin: AdminUser, idempotency_key: IdempotencyKey = None
):
    """Queue the export (job ``datasets.export``); download the zip from
    ``GET /dataset/export/{job_id}`` when the job has succeeded."""
    return datasets_service.enqueue_export(
        session, created_by_id=admin.id, idempotency_key=idempotency_key
    )


@router.get(
    "/export/{job_id}",
    response_class=Response,
    responses={
        200: {"content": {"application/zip": {}}, "description": "the dataset zip"},
        409: {"model": ErrorRead, "description": "the export job has not succeeded (yet)"},
    },
)
def download_export(job_id: IdPath, session: SessionDep, _admin: AdminUser) -> Response:
    filename, data = datasets_service.get_export_download(session, job_id)
    return Response(
        content=data, media_type="application/zip", headers=attachment_headers(filename)
    )


@router.post("/import", response_model=JobRead, status_code=status.HTTP_202_ACCEPTED)
def import_dataset(
    session: SessionDep,
    settings: SettingsDep,
    admin: AdminUser,
    file: Annotated[UploadFile, File(description="a dataset zip")],
    idempotency_key: IdempotencyKey = None,
):
    """Queue the import (job ``datasets.import``) after checking the zip's layout and size;
    ``GET /jobs/{id}`` shows its progress, and its ``result`` the counts
    ``{"fragments", "blends", "labels"}`` when it has succeeded (a malformed file fails the
    job with the file and line, and nothing is written)."""
    data = read_capped(file, settings.max_upload_bytes)
    return datasets_service.enqueue_import(
        session, data, created_by_id=admin.id, max_bytes=settings.max_upload_bytes,
        idempotency_key=idempotency_key,
    )
