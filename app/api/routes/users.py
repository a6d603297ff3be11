"""User administration (admin only): accounts, one-time login links, API tokens."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta
from typing import Annotated

from fastapi import APIRouter, Query, Request, status

from app.api.deps import AdminUser, IdPath, PageDep, SessionDep, SettingsDep
from app.api.routing import AppRoute
from app.schemas.common import ERROR_RESPONSES
from app.schemas.users import (
    ApiTokenCreate,
    ApiTokenCreated,
    ApiTokenList,
    ApiTokenRead,
    ApiTokenRotate,
    LoginCodeRead,
    Role,
    UserCreate,
    UserCreated,
    UserList,
    UserRead,
)
from app.services import auth as auth_service
from app.services import users as users_service

router = APIRouter(prefix="/users", tags=["users"], responses=ERROR_RESPONSES, route_class=AppRoute)


def _expiry(days: int | None) -> datetime | None:
    return None if days is None else datetime.now(UTC) + timedelta(days=days)


@router.post("", response_model=UserCreated, status_code=status.HTTP_201_CREATED)
def create_user(body: UserCreate, session: SessionDep, settings: SettingsDep, _admin: AdminUser):
    user, token = users_service.create_user(session, body.name, body.role, secret=settings.secret)
    return UserCreated(user=UserRead.model_validate(user), token=token)


@router.get("", response_model=UserList)
def list_users(
    session: SessionDep,
    _admin: AdminUser,
    page: PageDep,
    role: Annotated[Role | None, Query()] = None,
):
    items, total = users_service.list_users(
        session, role=role, limit=page.limit, offset=page.offset
    )
    return {"items": items, "total": total}


@router.post(
    "/{user_id}/login-codes", response_model=LoginCodeRead, status_code=status.HTTP_201_CREATED
)
def create_login_code(
    user_id: IdPath, request: Request, session: SessionDep, settings: SettingsDep,
    _admin: AdminUser,
):
    """A one-time login link for the user (valid ``MOTIONSTYLE_LOGIN_CODE_TTL_S`` seconds)."""
    row, code = auth_service.create_login_code(
        session, user_id, secret=settings.secret, ttl_s=settings.login_code_ttl_s
    )
    return LoginCodeRead(
        code=code, link=f"{request.base_url}#login={code}", expires_at=row.expires_at
    )


@router.get("/{user_id}/tokens", response_model=ApiTokenList)
def list_tokens(user_id: IdPath, session: SessionDep, _admin: AdminUser):
    items = auth_service.list_api_tokens(session, user_id)
    return {"items": items, "total": len(items)}


@router.post(
    "/{user_id}/tokens", response_model=ApiTokenCreated, status_code=status.HTTP_201_CREATED
)
def create_token(
    user_id: IdPath, body: ApiTokenCreate, session: SessionDep, settings: SettingsDep,
    _admin: AdminUser,
):
    row, token = auth_service.create_api_token(
        session, user_id, secret=settings.secret, name=body.name,
        expires_at=_expiry(body.expires_in_days),
    )
    return ApiTokenCreated(api_token=ApiTokenRead.model_validate(row), token=token)


@router.post(
    "/{user_id}/tokens/{token_id}/rotate",
    response_model=ApiTokenCreated,
    status_code=status.HTTP_201_CREATED,
)
def rotate_token(
    user_id: IdPath, token_id: IdPath, body: ApiTokenRotate, session: SessionDep,
    settings: SettingsDep, _admin: AdminUser,
):
    """Revoke the token and issue its replacement (same name)."""
    row, token = auth_service.rotate_api_token(
        session, user_id, token_id, secret=settings.secret,
        expires_at=_expiry(body.expires_in_days),
    )
    return ApiTokenCreated(api_token=ApiTokenRead.model_validate(row), token=token)


@router.post("/{user_id}/tokens/{token_id}/revoke", response_model=ApiTokenRead)
def revoke_token(user_id: IdPath, token_id: IdPath, session: SessionDep, _admin: AdminUser):
    return auth_service.revoke_api_token(session, user_id, token_id)
