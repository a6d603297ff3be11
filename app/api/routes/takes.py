"""Takes: BVH upload (multipart, size and frame limits), list, read, BVH and motion."""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, Depends, File, Form, Query, Response, UploadFile, status

from app.api.deps import IdPath, PageDep, SessionDep, SettingsDep, require_roles
from app.api.downloads import attachment_headers
from app.api.routing import AppRoute
from app.errors import PayloadTooLarge
from app.schemas.common import ERROR_RESPONSES, DbId
from app.schemas.fragments import FragmentCreate, FragmentList, FragmentRead
from app.schemas.gait import (
    FragmentsFromSuggestions,
    GaitFoot,
    GaitUnit,
    SuggestedFragmentList,
)
from app.schemas.takes import MotionView, TakeList, TakeRead
from app.services import fragments as fragments_service
from app.services import gait as gait_service
from app.services import takes as takes_service
from app.services.estimates import with_estimates
from app.services.motion_views import motion_view
from app.tables.users import User

router = APIRouter(prefix="/takes", tags=["takes"], responses=ERROR_RESPONSES, route_class=AppRoute)
Uploader = Annotated[User, Depends(require_roles("admin", "client"))]
Reader = Uploader  # reads are scoped to the caller's takes (app.access)
Admin = Annotated[User, Depends(require_roles("admin"))]
READ_CHUNK_BYTES = 1 << 20


def read_capped(upload: UploadFile, max_bytes: int) -> bytes:
    """Read an upload in chunks, refusing more than ``max_bytes``."""
    chunks, size = [], 0
    while chunk := upload.file.read(READ_CHUNK_BYTES):
        size += len(chunk)
        if size > max_bytes:
            raise PayloadTooLarge(f"the file is larger than the limit of {max_bytes} bytes")
        chunks.append(chunk)
    return b"".join(chunks)


@router.post(
    "",
    response_model=TakeRead,
    status_code=status.HTTP_201_CREATED,
    responses={413: {"description": "file too large"}},
)
def upload_take(
    session: SessionDep,
    settings: SettingsDep,
    user: Uploader,
    file: Annotated[UploadFile, File(description="a BVH file")],
    name: Annotated[str | None, Form(max_length=255)] = None,
    performer: Annotated[str, Form(max_length=255)] = "",
    description: Annotated[str, Form(max_length=10_000)] = "",
):
    data = read_capped(file, settings.max_upload_bytes)
    return takes_service.create_take(
        session,
        data,
        filename=file.filename,
        name=name,
        performer=performer,
        description=description,
        created_by_id=user.id,
        max_bytes=settings.max_upload_bytes,
        max_frames=settings.max_frames,
        max_joints=settings.max_joints,
        max_frame_joints=settings.max_frame_joints,
        fps_range=(settings.min_fps, settings.max_fps),
    )


@router.get("", response_model=TakeList)
def list_takes(
    session: SessionDep,
    user: Reader,
    page: PageDep,
    skeleton_id: Annotated[DbId | None, Query()] = None,
    performer: Annotated[str | None, Query(max_length=255)] = None,
    source: Annotated[Literal["upload", "demo", "transfer"] | None, Query()] = None,
    q: Annotated[str | None, Query(max_length=255, description="text search")] = None,
):
    items, total = takes_service.list_takes(
        session,
        skeleton_id=skeleton_id,
        performer=performer,
        source=source,
        q=q,
        limit=page.limit,
        offset=page.offset,
        user=user,
    )
    return {"items": items, "total": total}


@router.get("/{take_id}", response_model=TakeRead)
def get_take(take_id: IdPath, session: SessionDep, user: Reader):
    return takes_service.get_readable_take(session, take_id, user)


@router.get(
    "/{take_id}/bvh",
    response_class=Response,
    responses={200: {"content": {"text/plain": {}}, "description": "the original BVH file"}},
)
def get_take_bvh(take_id: IdPath, session: SessionDep, user: Reader) -> Response:
    filename, data = takes_service.get_take_bvh(session, take_id, user=user)
    return Response(
        content=data,
        media_type="text/plain",
        headers=attachment_headers(filename),
    )


@router.get("/{take_id}/motion", response_model=MotionView, response_model_exclude_none=True)
def get_take_motion(
    take_id: IdPath,
    session: SessionDep,
    user: Reader,
    format: Annotated[Literal["json"], Query(description="only compact JSON so far")] = "json",
    start: Annotated[int | None, Query(ge=0, le=10**9, description="first frame")] = None,
    end: Annotated[int | None, Query(ge=1, le=10**9, description="end frame (exclusive)")] = None,
):
    """World joint positions of the take, or of frames ``[start, end)`` of it."""
    return motion_view(
        takes_service.load_readable_take_motion(
            session, take_id, user=user, start=start, end=end
        )
    )


@router.post(
    "/{take_id}/fragments", response_model=FragmentRead, status_code=status.HTTP_201_CREATED
)
def create_fragment(take_id: IdPath, body: FragmentCreate, session: SessionDep, admin: Admin):
    """Admins. The fragment, with the machine Effort estimate computed for it."""
    fragment = fragments_service.create_fragment(
        session, take_id, action=body.action, start=body.start, end=body.end, whole=body.whole
    )
    return with_estimates(session, admin, "fragment", [fragment], FragmentRead)[0]


@router.get("/{take_id}/suggested-fragments", response_model=SuggestedFragmentList)
def suggest_fragments(
    take_id: IdPath,
    session: SessionDep,
    user: Reader,
    unit: Annotated[GaitUnit, Query(description="stride (same foot) or step")] = "stride",
    foot: Annotated[GaitFoot, Query(description="auto: one foot's strides; every step")] = "auto",
    min_duration: Annotated[float | None, Query(gt=0, le=60, description="seconds")] = None,
    max_duration: Annotated[float | None, Query(gt=0, le=60, description="seconds")] = None,
):
    """Gait cycles found from the take's foot contacts, offered as fragments."""
    takes_service.get_readable_take(session, take_id, user)
    return gait_service.suggest_fragments(
        session, take_id, unit=unit, foot=foot,
        min_duration=min_duration, max_duration=max_duration,
    )


@router.post(
    "/{take_id}/fragments/from-suggestions",
    response_model=FragmentList,
    status_code=status.HTTP_201_CREATED,
    responses={409: {"description": "a fragment with that range and action exists"}},
)
def create_fragments_from_suggestions(
    take_id: IdPath, body: FragmentsFromSuggestions, session: SessionDep, admin: Admin
):
    """Admins. The chosen suggestions (all when ``ranges`` is null) as fragments named
    ``action``, in one transaction, each with its machine Effort estimate."""
    fragments = gait_service.create_fragments_from_suggestions(
        session,
        take_id,
        action=body.action,
        unit=body.unit,
        foot=body.foot,
        min_duration=body.min_duration,
        max_duration=body.max_duration,
        ranges=None if body.ranges is None else [(r.start, r.end) for r in body.ranges],
    )
    items = with_estimates(session, admin, "fragment", fragments, FragmentRead)
    return {"items": items, "total": len(items)}
