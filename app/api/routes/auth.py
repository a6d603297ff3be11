"""Browser login with an API token (sets the session cookie), logout, ``me`` and ``session``.

``GET /auth/me`` is for API clients (401 without a valid token). ``GET /auth/session`` is
what a page asks on load: 200 whether or not anyone is logged in, so a logged-out visit
shows the login page without an error in the browser's console.
"""

from __future__ import annotations

from fastapi import APIRouter, Depends, Response, status
from fastapi.concurrency import run_in_threadpool

from app.api.deps import SESSION_COOKIE, CurrentUser, SessionDep, SettingsDep, optional_token
from app.api.routing import AppRoute
from app.errors import Unauthorized
from app.schemas.common import ERROR_RESPONSES
from app.schemas.users import LoginRequest, SessionRead, UserRead
from app.services import users as users_service

router = APIRouter(prefix="/auth", tags=["auth"], responses=ERROR_RESPONSES, route_class=AppRoute)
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


def _session_user(session, token: str | None):
    if not token:
        return None
    try:
        user = users_service.authenticate(session, token)
    except Unauthorized:
        return None
    session.commit()
    return user


@router.get("/session", response_model=SessionRead)
async def current_session(
    session: SessionDep, token: str | None = Depends(optional_token)
) -> SessionRead:
    """Who is logged in: ``{"user": ...}``, or ``{"user": null}`` (never 401)."""
    user = await run_in_threadpool(_session_user, session, token)
    return SessionRead(user=UserRead.model_validate(user) if user is not None else None)
