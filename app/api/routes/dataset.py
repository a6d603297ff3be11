"""Dataset export / import (zip of the DATASET folder format)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, File, Response, UploadFile, status

from app.api.deps import AdminUser, SessionDep, SettingsDep
from app.api.downloads import attachment_headers
from app.api.routes.takes import read_capped
from app.api.routing import AppRoute
from app.schemas.common import ERROR_RESPONSES
from app.schemas.dataset import DatasetImportResult
from app.services import datasets as datasets_service

router = APIRouter(
    prefix="/dataset", tags=["dataset"], responses=ERROR_RESPONSES, route_class=AppRoute
)


@router.get(
    "/export",
    response_class=Response,
    responses={200: {"content": {"application/zip": {}}, "description": "the dataset zip"}},
)
def export_dataset(session: SessionDep, _admin: AdminUser) -> Response:
    data, _counts = datasets_service.export_dataset(session)
    return Response(
        content=data,
        media_type="application/zip",
        headers=attachment_headers("motionstyle-dataset.zip"),
    )


@router.post("/import", response_model=DatasetImportResult, status_code=status.HTTP_201_CREATED)
def import_dataset(
    session: SessionDep,
    settings: SettingsDep,
    admin: AdminUser,
    file: Annotated[UploadFile, File(description="a dataset zip")],
):
    data = read_capped(file, settings.max_upload_bytes)
    return datasets_service.import_dataset(
        session, data, created_by_id=admin.id, max_bytes=settings.max_upload_bytes
    )
