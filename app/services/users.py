"""Users and API tokens. Tokens are random; only their SHA-256 is stored."""

from __future__ import annotations

import hashlib
import logging
import secrets

from sqlalchemy import func, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from app.errors import Conflict, InvalidInput, NotFound, Unauthorized
from app.models.users import ROLES, User

logger = logging.getLogger(__name__)
TOKEN_BYTES = 32
FIRST_ADMIN_NAME = "admin"


def new_token() -> str:
    """A fresh URL-safe API token (256 random bits)."""
    return secrets.token_urlsafe(TOKEN_BYTES)


def hash_token(token: str) -> str:
    """Hex SHA-256 of ``token``: what the database stores."""
    return hashlib.sha256(token.encode("utf-8")).hexdigest()


def _check_role(role: str) -> None:
    if role not in ROLES:
        raise InvalidInput(f"role must be one of {', '.join(ROLES)}, got {role!r}")


def create_user(session: Session, name: str, role: str) -> tuple[User, str]:
    """Create a user and return it with its token (the only time the token is known)."""
    name = name.strip()
    if not name:
        raise InvalidInput("user name must not be empty")
    _check_role(role)
    if session.scalar(select(User.id).where(User.name == name)) is not None:
        raise Conflict(f"a user named {name!r} already exists", code="user_exists")
    token = new_token()
    user = User(name=name, role=role, token_hash=hash_token(token))
    session.add(user)
    try:
        session.commit()
    except IntegrityError as exc:
        session.rollback()
        raise Conflict(f"a user named {name!r} already exists", code="user_exists") from exc
    return user, token


def get_user(session: Session, user_id: int) -> User:
    user = session.get(User, user_id)
    if user is None:
        raise NotFound(f"user {user_id} does not exist")
    return user


def get_user_by_name(session: Session, name: str) -> User:
    user = session.scalar(select(User).where(User.name == name))
    if user is None:
        raise NotFound(f"user {name!r} does not exist")
    return user


def list_users(
    session: Session, *, role: str | None = None, limit: int = 50, offset: int = 0
) -> tuple[list[User], int]:
    query = select(User)
    if role is not None:
        query = query.where(User.role == role)
    total = session.scalar(select(func.count()).select_from(query.subquery())) or 0
    items = session.scalars(query.order_by(User.id).limit(limit).offset(offset)).all()
    return list(items), int(total)


def authenticate(session: Session, token: str) -> User:
    """The user owning ``token``; :class:`Unauthorized` for an unknown token."""
    user = session.scalar(select(User).where(User.token_hash == hash_token(token)))
    if user is None:
        raise Unauthorized("the token is not valid (unknown or revoked)", code="invalid_token")
    return user


def rotate_token(session: Session, user_id: int) -> str:
    """Give a user a new token (the old one stops working) and return it."""
    user = get_user(session, user_id)
    token = new_token()
    user.token_hash = hash_token(token)
    session.commit()
    return token


def ensure_first_admin(session: Session) -> tuple[User, str] | None:
    """On an empty users table create the admin account; return it and its token.

    Returns None when any user exists (or another process created the admin first).
    """
    if session.scalar(select(func.count()).select_from(User)):
        return None
    try:
        return create_user(session, FIRST_ADMIN_NAME, "admin")
    except Conflict:
        return None
