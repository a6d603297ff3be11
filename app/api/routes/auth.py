"""Browser login with an API token (sets the session cookie), logout and ``me``."""

from __future__ import annotations

from fastapi import APIRouter, Response, status

from app.api.deps import SESSION_COOKIE, CurrentUser, SessionDep, SettingsDep
from app.schemas.common import ERROR_RESPONSES
from app.schemas.users import LoginRequest, UserRead
from app.services import users as users_service

router = APIRouter(prefix="/auth", tags=["auth"], responses=ERROR_RESPONSES)
COOKIE_MAX_AGE_S = 30 * 24 * 3600


@router.post("/login", response_model=UserRead)
def login(body: LoginRequest, response: Response, session: SessionDep, settings: SettingsDep):
    user = users_service.authenticate(session, body.token)
    response.set_cookie(
        SESSION_COOKIE,
        body.token,
        max_age=COOKIE_MAX_AGE_S,
        httponly=True,
        samesite="lax",
        secure=settings.environment == "production",
        path="/",
    )
    return user


@router.post("/logout", status_code=status.HTTP_204_NO_CONTENT)
def logout(_user: CurrentUser) -> Response:
    response = Response(status_code=status.HTTP_204_NO_CONTENT)
    response.delete_cookie(SESSION_COOKIE, path="/")
    return response


@router.get("/me", response_model=UserRead)
def me(user: CurrentUser):
    return user
