"""User administration (admin only)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query, status

from app.api.deps import AdminUser, PageDep, SessionDep
from app.api.routing import AppRoute
from app.schemas.common import ERROR_RESPONSES
from app.schemas.users import Role, UserCreate, UserCreated, UserList, UserRead
from app.services import users as users_service

router = APIRouter(prefix="/users", tags=["users"], responses=ERROR_RESPONSES, route_class=AppRoute)


@router.post("", response_model=UserCreated, status_code=status.HTTP_201_CREATED)
def create_user(body: UserCreate, session: SessionDep, _admin: AdminUser):
    user, token = users_service.create_user(session, body.name, body.role)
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
