"""Request dependencies: the session, the settings and the calling user."""

from __future__ import annotations

from collections.abc import AsyncIterator, Awaitable, Callable
from dataclasses import dataclass, field
from typing import Annotated, Literal

from fastapi import Depends, Header, Path, Query, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.security import APIKeyCookie, HTTPAuthorizationCredentials, HTTPBearer
from sqlalchemy.orm import Session

from app.errors import Forbidden, Unauthorized
from app.services import auth as auth_service
from app.settings import Settings
from app.tables.users import User

SESSION_COOKIE = "motionstyle_session"

_bearer = HTTPBearer(auto_error=False, description="API token")
_cookie = APIKeyCookie(name=SESSION_COOKIE, auto_error=False, description="browser login")


async def get_session(request: Request) -> AsyncIterator[Session]:
    """One session per request, always closed.

    Async on purpose: opening a session does no I/O, and closing one after the endpoint
    committed only hands its connection back (after a read-only endpoint, one ROLLBACK), so
    neither needs a thread. A sync generator would cost two thread-pool hand-offs per
    request (enter and exit).
    """
    session = request.app.state.session_factory()
    try:
        yield session
    finally:
        session.close()


async def get_app_settings(request: Request) -> Settings:
    return request.app.state.settings


SessionDep = Annotated[Session, Depends(get_session)]
SettingsDep = Annotated[Settings, Depends(get_app_settings)]


@dataclass(frozen=True)
class Credential:
    """What the request presented: an API token (``bearer``) or the browser's session id
    (``session``, from the cookie), with the server secret that keys their hashes."""

    kind: Literal["bearer", "session"]
    value: str
    secret: str = field(repr=False)


async def optional_token(
    bearer: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)],
    cookie: Annotated[str | None, Depends(_cookie)],
    settings: SettingsDep,
) -> Credential | None:
    """The Bearer token, else the session cookie, else None."""
    if bearer is not None and bearer.credentials:
        return Credential("bearer", bearer.credentials, settings.secret)
    if cookie:
        return Credential("session", cookie, settings.secret)
    return None


async def get_token(token: Annotated[Credential | None, Depends(optional_token)]) -> Credential:
    """The Bearer token, else the session cookie; 401 when there is neither."""
    if token is None:
        raise Unauthorized(
            "authentication required: send 'Authorization: Bearer <token>' or log in"
        )
    return token


Token = Annotated[Credential, Depends(get_token)]


def authenticate(session: Session, credential: Credential) -> User:
    """The user behind an API token (``api_tokens``) or a session cookie (``sessions``);
    :class:`Unauthorized` when it is unknown, expired, revoked or logged out."""
    if credential.kind == "bearer":
        return auth_service.authenticate_token(
            session, credential.value, secret=credential.secret
        )
    return auth_service.authenticate_session(session, credential.value, secret=credential.secret)


def check_role(user: User, allowed: tuple[str, ...]) -> User:
    """``user`` if their role is one of ``allowed``; else 403."""
    if user.role not in allowed:
        raise Forbidden(
            f"this action needs the role {' or '.join(allowed)}; "
            f"user {user.name!r} has the role {user.role}"
        )
    return user


def _authenticate(session: Session, token: Credential) -> User:
    user = authenticate(session, token)
    # end the read transaction: the connection goes back to the pool while the request
    # waits for the endpoint's thread (the user stays loaded: expire_on_commit is off)
    session.commit()
    return user


async def get_current_user(session: SessionDep, token: Token) -> User:
    """The user owning the token (one thread-pool hand-off for the look-up); 401 otherwise."""
    return await run_in_threadpool(_authenticate, session, token)


CurrentUser = Annotated[User, Depends(get_current_user)]


def require_roles(*roles: str) -> Callable[[User], Awaitable[User]]:
    """Dependency factory: the current user, if their role is one of ``roles``; else 403."""
    allowed = tuple(roles)

    async def _check(user: CurrentUser) -> User:  # no I/O: stays off the thread pool
        return check_role(user, allowed)

    return _check


EXPERT_ROLES = ("expert", "admin")


def authenticate_here(session: Session, token: Credential, roles: tuple[str, ...]) -> User:
    """Authenticate inside a sync endpoint's own thread, in its transaction.

    For the labelling hot path (next item, submit): a ``CurrentUser`` dependency costs a
    thread-pool hand-off of its own before the endpoint's. Without it (and with
    ``next_item`` committing once), 10 experts labelling at a pace on a 2-core machine saw
    the p95 of next item fall from 22.0 to 18.3 ms on SQLite and from 51.6 to 32.4 ms on
    PostgreSQL (interleaved runs of both versions). Endpoints taking ``Token`` and calling
    this check the same things in the same order, after the request body is validated.
    """
    return check_role(authenticate(session, token), roles)


AdminUser = Annotated[User, Depends(require_roles("admin"))]
ExpertUser = Annotated[User, Depends(require_roles(*EXPERT_ROLES))]
ClientUser = Annotated[User, Depends(require_roles("client", "admin"))]

MAX_LIMIT = 500
MAX_OFFSET = 10**9
MAX_ID = 2**31 - 1

IdPath = Annotated[int, Path(ge=1, le=MAX_ID, description="row id")]


class Page:
    """``?limit=50&offset=0`` with ``limit <= 500``."""

    def __init__(
        self,
        limit: Annotated[int, Query(ge=1, le=MAX_LIMIT, description="page size")] = 50,
        offset: Annotated[int, Query(ge=0, le=MAX_OFFSET, description="items to skip")] = 0,
    ) -> None:
        self.limit = limit
        self.offset = offset


PageDep = Annotated[Page, Depends(Page)]

IdempotencyKey = Annotated[
    str | None,
    Header(
        alias="Idempotency-Key",
        min_length=1,
        max_length=90,
        description="retry-safe job creation: the same key returns the same job",
    ),
]
