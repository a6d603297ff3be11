"""Credentials: API tokens, one-time login codes and browser sessions.

Every secret value (token, code, session id) is 256 random bits shown once; the database keeps
only its keyed hash, HMAC-SHA256 under the server secret (``Settings.secret_key``), so a copy
of the database alone neither logs anyone in nor lets anyone test guesses offline.

- An **API token** (``Authorization: Bearer``) belongs to a user, has a name, may expire and
  can be revoked; rotating one revokes it and issues a new one with the same name.
- A **login code** is what a login link ``/#login=CODE`` carries: it lives
  ``Settings.login_code_ttl_s`` seconds and is claimed by one guarded UPDATE, so two requests
  racing with the same code cannot both log in.
- A **session** is what the browser's cookie carries after a login code was exchanged for it;
  it ends at ``expires_at`` or when ``POST /auth/logout`` deletes its row.

Functions that depend on the time take ``now`` (default: the current UTC time).
"""

from __future__ import annotations

import hashlib
import hmac
import secrets
from datetime import UTC, datetime, timedelta

from sqlalchemy import delete, select, update
from sqlalchemy.orm import Session

from app.errors import NotFound, Unauthorized
from app.tables.auth import ApiToken, LoginCode, UserSession
from app.tables.users import User

SECRET_BYTES = 32
LAST_SEEN_RESOLUTION_S = 300.0  # a session's last_seen is written at most this often
INVALID_TOKEN_DETAIL = "the token is not valid (unknown, expired or revoked)"


def _now(now: datetime | None) -> datetime:
    return now if now is not None else datetime.now(UTC)


def new_secret_value() -> str:
    """A fresh URL-safe secret (256 random bits) for a token, code or session id."""
    return secrets.token_urlsafe(SECRET_BYTES)


def keyed_hash(secret: str, value: str) -> str:
    """Hex HMAC-SHA256 of ``value`` under the server ``secret``: what the database stores."""
    return hmac.new(secret.encode("utf-8"), value.encode("utf-8"), hashlib.sha256).hexdigest()


def _legacy_hash(value: str) -> str:
    return hashlib.sha256(value.encode("utf-8")).hexdigest()


# --- API tokens -----------------------------------------------------------------------


def add_api_token(
    session: Session,
    user_id: int,
    *,
    secret: str,
    name: str = "default",
    expires_at: datetime | None = None,
) -> tuple[ApiToken, str]:
    """Add (and flush) a token row for ``user_id``; return it with the token (known only now)."""
    token = new_secret_value()
    row = ApiToken(
        user_id=user_id, name=name, token_hash=keyed_hash(secret, token), expires_at=expires_at
    )
    session.add(row)
    session.flush()
    return row, token


def create_api_token(
    session: Session,
    user_id: int,
    *,
    secret: str,
    name: str = "default",
    expires_at: datetime | None = None,
) -> tuple[ApiToken, str]:
    """Issue a new API token for an existing user."""
    _get_user(session, user_id)
    row, token = add_api_token(session, user_id, secret=secret, name=name, expires_at=expires_at)
    session.commit()
    return row, token


def list_api_tokens(session: Session, user_id: int) -> list[ApiToken]:
    """The user's tokens, newest first (revoked and expired ones included)."""
    _get_user(session, user_id)
    rows = session.scalars(
        select(ApiToken).where(ApiToken.user_id == user_id).order_by(ApiToken.id.desc())
    )
    return list(rows)


def _get_api_token(session: Session, user_id: int, token_id: int) -> ApiToken:
    row = session.get(ApiToken, token_id)
    if row is None or row.user_id != user_id:
        raise NotFound(f"user {user_id} has no API token {token_id}")
    return row


def revoke_api_token(
    session: Session, user_id: int, token_id: int, *, now: datetime | None = None
) -> ApiToken:
    """Revoke a token (it answers 401 from now on); revoking twice keeps the first time."""
    row = _get_api_token(session, user_id, token_id)
    if row.revoked_at is None:
        row.revoked_at = _now(now)
    session.commit()
    return row


def rotate_api_token(
    session: Session,
    user_id: int,
    token_id: int,
    *,
    secret: str,
    expires_at: datetime | None = None,
    now: datetime | None = None,
) -> tuple[ApiToken, str]:
    """Revoke a token and issue its replacement (same name) in one transaction."""
    old = _get_api_token(session, user_id, token_id)
    if old.revoked_at is None:
        old.revoked_at = _now(now)
    row, token = add_api_token(
        session, user_id, secret=secret, name=old.name, expires_at=expires_at
    )
    session.commit()
    return row, token


def authenticate_token(
    session: Session, token: str, *, secret: str, now: datetime | None = None
) -> User:
    """The user owning the API ``token``; :class:`Unauthorized` when it is unknown, expired
    or revoked. A token still in the migrated ``sha256`` scheme is re-hashed on its first use."""
    now = _now(now)
    # the token and its user in one statement: every authenticated request makes it
    found = session.execute(
        select(ApiToken, User)
        .join(User, User.id == ApiToken.user_id)
        .where(ApiToken.token_hash == keyed_hash(secret, token))
    ).first()
    row, user = found if found is not None else (None, None)
    if row is None:
        row = session.scalar(
            select(ApiToken).where(
                ApiToken.token_hash == _legacy_hash(token), ApiToken.scheme == "sha256"
            )
        )
        if row is not None and row.revoked_at is None:
            row.token_hash = keyed_hash(secret, token)
            row.scheme = "hmac-sha256"
            session.flush()
    if row is None or row.revoked_at is not None or (
        row.expires_at is not None and row.expires_at <= now
    ):
        raise Unauthorized(INVALID_TOKEN_DETAIL, code="invalid_token")
    if user is None:  # a migrated token, found by its legacy hash
        user = session.get(User, row.user_id)
    if user is None:  # pragma: no cover - the foreign key cascades
        raise Unauthorized(INVALID_TOKEN_DETAIL, code="invalid_token")
    return user


# --- login codes and sessions ---------------------------------------------------------


def create_login_code(
    session: Session, user_id: int, *, secret: str, ttl_s: float, now: datetime | None = None
) -> tuple[LoginCode, str]:
    """A one-time login code for ``user_id``, valid ``ttl_s`` seconds; returns the row and
    the code (known only now)."""
    _get_user(session, user_id)
    now = _now(now)
    code = new_secret_value()
    row = LoginCode(
        user_id=user_id,
        code_hash=keyed_hash(secret, code),
        created_at=now,
        expires_at=now + timedelta(seconds=ttl_s),
    )
    session.add(row)
    session.commit()
    return row, code


def login_with_code(
    session: Session, code: str, *, secret: str, session_ttl_s: float, now: datetime | None = None
) -> tuple[User, str, UserSession]:
    """Claim a login code and open a session for its user.

    The claim is one guarded UPDATE (``used_at IS NULL AND expires_at > now``): of two
    requests with the same code, exactly one changes the row. Returns the user, the new
    session id (for the cookie; known only now) and the session row.
    """
    now = _now(now)
    code_hash = keyed_hash(secret, code)
    claimed = session.execute(
        update(LoginCode)
        .where(
            LoginCode.code_hash == code_hash,
            LoginCode.used_at.is_(None),
            LoginCode.expires_at > now,
        )
        .values(used_at=now)
        .execution_options(synchronize_session=False)
    )
    if claimed.rowcount != 1:
        session.rollback()
        raise Unauthorized(
            "the login code is not valid (unknown, already used or expired); "
            "ask an administrator for a new login link",
            code="invalid_login_code",
        )
    user_id = session.scalar(select(LoginCode.user_id).where(LoginCode.code_hash == code_hash))
    user = session.get(User, user_id) if user_id is not None else None
    if user is None:  # pragma: no cover - the claimed code's foreign key cascades
        session.rollback()
        raise Unauthorized("the login code's user no longer exists", code="invalid_login_code")
    session_id = new_secret_value()
    row = UserSession(
        user_id=user_id,
        session_hash=keyed_hash(secret, session_id),
        created_at=now,
        expires_at=now + timedelta(seconds=session_ttl_s),
        last_seen=now,
    )
    session.add(row)
    _delete_expired(session, now)
    session.commit()
    return user, session_id, row


def _delete_expired(session: Session, now: datetime) -> None:
    """Housekeeping with each login: drop ended sessions and codes that can no longer work."""
    session.execute(delete(UserSession).where(UserSession.expires_at <= now))
    session.execute(delete(LoginCode).where(LoginCode.expires_at <= now))


def authenticate_session(
    session: Session, session_id: str, *, secret: str, now: datetime | None = None
) -> User:
    """The user of the browser session ``session_id``; :class:`Unauthorized` when it is
    unknown, expired or logged out."""
    now = _now(now)
    found = session.execute(
        select(UserSession, User)
        .join(User, User.id == UserSession.user_id)
        .where(UserSession.session_hash == keyed_hash(secret, session_id))
    ).first()
    row, user = found if found is not None else (None, None)
    if row is None or row.expires_at <= now:
        raise Unauthorized(
            "the session has ended (logged out or expired); log in again", code="invalid_session"
        )
    if (now - row.last_seen).total_seconds() > LAST_SEEN_RESOLUTION_S:
        row.last_seen = now
        session.flush()
    return user


def end_session(session: Session, session_id: str, *, secret: str) -> bool:
    """Delete the session row (logout); True when there was one."""
    result = session.execute(
        delete(UserSession).where(UserSession.session_hash == keyed_hash(secret, session_id))
    )
    session.commit()
    return bool(result.rowcount)


def _get_user(session: Session, user_id: int) -> User:
    user = session.get(User, user_id)
    if user is None:
        raise NotFound(f"user {user_id} does not exist")
    return user
