"""Browser login with a one-time code (opens a server-side session, sets its cookie), logout
(ends that session), ``me`` and ``session``.

``GET /auth/me`` is for API clients (401 without a valid token). ``GET /auth/session`` is
what a page asks on load: 200 whether or not anyone is logged in, so a logged-out visit
shows the login page without an error in the browser's console.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Depends, Request, Response, status
from fastapi.concurrency import run_in_threadpool

from app.api.deps import (
    SESSION_COOKIE,
    Credential,
    CurrentUser,
    SessionDep,
    SettingsDep,
    authenticate,
    optional_token,
)
from app.api.routing import AppRoute
from app.errors import Unauthorized
from app.schemas.common import ERROR_RESPONSES
from app.schemas.users import LoginRequest, SessionRead, UserRead
from app.services import auth as auth_service

router = APIRouter(prefix="/auth", tags=["auth"], responses=ERROR_RESPONSES, route_class=AppRoute)


@router.post("/login", response_model=UserRead)
def login(body: LoginRequest, response: Response, session: SessionDep, settings: SettingsDep):
    """Exchange a one-time login code for a browser session (the cookie carries its id)."""
    user, session_id, row = auth_service.login_with_code(
        session, body.code, secret=settings.secret, session_ttl_s=settings.session_ttl_s
    )
    response.set_cookie(
        SESSION_COOKIE,
        session_id,
        max_age=int(settings.session_ttl_s),
        expires=row.expires_at,
        httponly=True,
        samesite="lax",
        secure=settings.environment == "production",
        path="/",
    )
    return user


@router.post("/logout", status_code=status.HTTP_204_NO_CONTENT)
def logout(
    request: Request, session: SessionDep, settings: SettingsDep, _user: CurrentUser
) -> Response:
    """End the browser session (its row is deleted: the cookie no longer works anywhere).
    A Bearer token stays valid: revoke API tokens through ``/users/{id}/tokens``."""
    session_id = request.cookies.get(SESSION_COOKIE)
    if session_id:
        auth_service.end_session(session, session_id, secret=settings.secret)
    response = Response(status_code=status.HTTP_204_NO_CONTENT)
    response.delete_cookie(SESSION_COOKIE, path="/")
    return response


@router.get("/me", response_model=UserRead)
def me(user: CurrentUser):
    return user


def _session_user(session, token: Credential | None):
    if token is None:
        return None
    try:
        user = authenticate(session, token)
    except Unauthorized:
        return None
    session.commit()
    return user


@router.get("/session", response_model=SessionRead)
async def current_session(
    session: SessionDep, token: Annotated[Credential | None, Depends(optional_token)]
) -> SessionRead:
    """Who is logged in: ``{"user": ...}``, or ``{"user": null}`` (never 401)."""
    user = await run_in_threadpool(_session_user, session, token)
    return SessionRead(user=UserRead.model_validate(user) if user is not None else None)
