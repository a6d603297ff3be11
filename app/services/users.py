"""Users. Their credentials (API tokens, login codes, sessions) are :mod:`app.services.auth`."""

from __future__ import annotations

import logging

from sqlalchemy import func, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from app.errors import Conflict, InvalidInput, NotFound
from app.services import auth
from app.tables.auth import LoginCode
from app.tables.users import ROLES, User

logger = logging.getLogger(__name__)
FIRST_ADMIN_NAME = "admin"


def _check_role(role: str) -> None:
    if role not in ROLES:
        raise InvalidInput(f"role must be one of {', '.join(ROLES)}, got {role!r}")


def create_user(
    session: Session, name: str, role: str, *, secret: str, with_token: bool = True
) -> tuple[User, str | None]:
    """Create a user with one API token (``default``) and return both (the only time the
    token is known); ``with_token=False`` creates no token (None)."""
    name = name.strip()
    if not name:
        raise InvalidInput("user name must not be empty")
    _check_role(role)
    if session.scalar(select(User.id).where(User.name == name)) is not None:
        raise Conflict(f"a user named {name!r} already exists", code="user_exists")
    user = User(name=name, role=role)
    session.add(user)
    token = None
    try:
        session.flush()
        if with_token:
            _row, token = auth.add_api_token(session, user.id, secret=secret)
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


def ensure_first_admin(
    session: Session, *, secret: str, code_ttl_s: float
) -> tuple[User, LoginCode, str] | None:
    """On an empty users table create the admin account (no API token) and a one-time login
    code for it; return the user, the code row and the code.

    Returns None when any user exists (or another process created the admin first).
    """
    if session.scalar(select(func.count()).select_from(User)):
        return None
    try:
        user, _ = create_user(session, FIRST_ADMIN_NAME, "admin", secret=secret, with_token=False)
    except Conflict:
        return None
    row, code = auth.create_login_code(session, user.id, secret=secret, ttl_s=code_ttl_s)
    return user, row, code
