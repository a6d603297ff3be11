"""``motionstyle serve``, ``motionstyle db upgrade|downgrade``, ``motionstyle users ...``
(create, login-code, tokens list|create|rotate|revoke)."""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from datetime import UTC, datetime, timedelta

from sqlalchemy.orm import Session

from app.cli.errors import UsageError
from app.errors import AppError
from app.settings import get_settings
from app.tables.users import ROLES

logger = logging.getLogger(__name__)


LOG_FORMAT = "%(asctime)s %(levelname)s %(name)s request_id=%(request_id)s %(message)s"


def _log_request_ids() -> None:
    """Put the request id on every log line written while serving."""
    from app.main import RequestIdFilter

    for handler in logging.getLogger().handlers:
        handler.addFilter(RequestIdFilter())
        handler.setFormatter(logging.Formatter(LOG_FORMAT))


def serving_app():
    """The application of one ``motionstyle serve --processes N`` process (uvicorn starts
    each from this import path), with the same logging as a single-process server. The
    parent did the one-time start-up (:func:`app.main.start_once`)."""
    from app.main import create_app

    logging.basicConfig(level=logging.INFO)
    _log_request_ids()
    settings = get_settings().model_copy(update={"seed_demo": False})
    return create_app(settings, bootstrap_admin=False)


def _serve(args: argparse.Namespace) -> int:
    import os

    import uvicorn

    from app.main import create_app, start_once
    from app.migrate import migrate

    _log_request_ids()
    settings = get_settings()
    updates = {key: value for key, value in (
        ("host", args.host), ("port", args.port), ("api_processes", args.processes)
    ) if value is not None}
    settings = settings.model_copy(update=updates)
    if settings.api_processes < 1:
        raise UsageError(f"--processes must be at least 1, got {settings.api_processes}")
    if settings.api_processes > 1 and settings.is_sqlite:
        raise UsageError(
            f"--processes {settings.api_processes} needs PostgreSQL: the embedded SQLite "
            "database is served from one process (set MOTIONSTYLE_DATABASE_URL)"
        )
    if settings.is_sqlite:
        settings.var_dir.mkdir(parents=True, exist_ok=True)
    logger.info(
        "serving on http://%s:%d (database %s, %d process%s)",
        settings.host,
        settings.port,
        "SQLite" if settings.is_sqlite else "PostgreSQL",
        settings.api_processes,
        "" if settings.api_processes == 1 else "es",
    )
    options = {"host": settings.host, "port": settings.port, "log_level": "info",
               "access_log": False}  # the app writes its own access lines with request ids
    if settings.api_processes == 1:
        migrate(settings.resolved_database_url)
        uvicorn.run(create_app(settings), **options)
        return 0
    start_once(settings)  # migrations, the first admin and the demo: once, not per process
    # each process builds its app from the environment: give them the one resolved secret
    # (a generated one would differ per process) and database
    os.environ["MOTIONSTYLE_SECRET_KEY"] = settings.secret
    os.environ["MOTIONSTYLE_DATABASE_URL"] = settings.resolved_database_url
    uvicorn.run("app.cli.service_cmds:serving_app", factory=True,
                workers=settings.api_processes, **options)
    return 0


def _db_upgrade(args: argparse.Namespace) -> int:
    from app.migrate import migrate

    migrate(get_settings().resolved_database_url, args.revision)
    return 0


def _db_downgrade(args: argparse.Namespace) -> int:
    from app.migrate import downgrade

    downgrade(get_settings().resolved_database_url, args.revision)
    return 0


@contextmanager
def _db_session() -> Iterator[Session]:
    from app.db import build_session_factory, engine_from_settings
    from app.migrate import migrate

    settings = get_settings()
    migrate(settings.resolved_database_url)
    engine = engine_from_settings(settings)
    try:
        with build_session_factory(engine)() as session:
            yield session
    finally:
        engine.dispose()


def _fail(command: str, exc: AppError) -> int:
    print(f"motionstyle users {command}: error: {exc.detail}", file=sys.stderr)
    return 1


def _expiry(days: int | None) -> datetime | None:
    return None if days is None else datetime.now(UTC) + timedelta(days=days)


def _describe_token(row) -> str:
    state = "revoked" if row.revoked_at else "active"
    if row.revoked_at is None and row.expires_at is not None:
        state = ("expired" if row.expires_at <= datetime.now(UTC) else "active") + (
            f", expires {row.expires_at.isoformat(timespec='seconds')}"
        )
    return f"{row.id}\t{row.name}\tcreated {row.created_at.isoformat(timespec='seconds')}\t{state}"


def _users_create(args: argparse.Namespace) -> int:
    from app.services.users import create_user

    settings = get_settings()
    with _db_session() as session:
        try:
            user, token = create_user(session, args.name, args.role, secret=settings.secret)
        except AppError as exc:
            return _fail("create", exc)
    print(f"created {user.role} {user.name!r} (id {user.id})")
    print(f"token (shown only now): {token}")
    print(f"one-time login link: `motionstyle users login-code {user.name}`")
    return 0


def _users_login_code(args: argparse.Namespace) -> int:
    from app.main import login_link
    from app.services.auth import create_login_code
    from app.services.users import get_user_by_name

    settings = get_settings()
    with _db_session() as session:
        try:
            user = get_user_by_name(session, args.name)
            row, code = create_login_code(
                session, user.id, secret=settings.secret, ttl_s=settings.login_code_ttl_s
            )
        except AppError as exc:
            return _fail("login-code", exc)
    print(f"one-time login link for {user.name!r} (works once, until "
          f"{row.expires_at.isoformat(timespec='seconds')}):")
    print(login_link(settings, code))
    return 0


def _tokens(args: argparse.Namespace) -> int:
    from app.services import auth
    from app.services.users import get_user_by_name

    settings = get_settings()
    action = args.tokens_command
    with _db_session() as session:
        try:
            user = get_user_by_name(session, args.name)
            if action == "list":
                for row in auth.list_api_tokens(session, user.id):
                    print(_describe_token(row))
                return 0
            if action == "revoke":
                row = auth.revoke_api_token(session, user.id, args.token_id)
                print(f"revoked: {_describe_token(row)}")
                return 0
            if action == "rotate":
                row, token = auth.rotate_api_token(
                    session, user.id, args.token_id, secret=settings.secret,
                    expires_at=_expiry(args.expires_days),
                )
            else:
                row, token = auth.create_api_token(
                    session, user.id, secret=settings.secret, name=args.token_name,
                    expires_at=_expiry(args.expires_days),
                )
        except AppError as exc:
            return _fail(f"tokens {action}", exc)
    print(f"new token: {_describe_token(row)}")
    print(f"token (shown only now): {token}")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    serve = subparsers.add_parser("serve", help="run the web service (UI + API)")
    serve.add_argument("--host", help="bind address (default from settings: 127.0.0.1)")
    serve.add_argument("--port", type=int, help="port (default from settings: 8000)")
    serve.add_argument(
        "--processes", type=int, metavar="N",
        help="web server processes, PostgreSQL only (default from settings "
        "MOTIONSTYLE_API_PROCESSES: 1); one per core keeps labelling fast with many experts",
    )
    serve.set_defaults(func=_serve)

    db = subparsers.add_parser("db", help="database migrations")
    db_sub = db.add_subparsers(dest="db_command", metavar="ACTION", required=True)
    up = db_sub.add_parser("upgrade", help="migrate to the newest schema (or REVISION)")
    up.add_argument("revision", nargs="?", default="head")
    up.set_defaults(func=_db_upgrade)
    down = db_sub.add_parser("downgrade", help="undo migrations (default: one step)")
    down.add_argument("revision", nargs="?", default="-1")
    down.set_defaults(func=_db_downgrade)

    users = subparsers.add_parser("users", help="manage user accounts")
    users_sub = users.add_subparsers(dest="users_command", metavar="ACTION", required=True)
    create = users_sub.add_parser("create", help="create a user and print its token once")
    create.add_argument("name")
    create.add_argument("--role", choices=ROLES, required=True)
    create.set_defaults(func=_users_create)
    code = users_sub.add_parser("login-code", help="print a one-time login link for a user")
    code.add_argument("name")
    code.set_defaults(func=_users_login_code)

    tokens = users_sub.add_parser("tokens", help="list, create, rotate or revoke API tokens")
    tokens_sub = tokens.add_subparsers(dest="tokens_command", metavar="ACTION", required=True)
    t_list = tokens_sub.add_parser("list", help="a user's tokens (id, name, created, state)")
    t_list.add_argument("name")
    t_create = tokens_sub.add_parser("create", help="issue a new token and print it once")
    t_create.add_argument("name")
    t_create.add_argument("--token-name", default="default", help="a label for the token")
    t_rotate = tokens_sub.add_parser("rotate", help="revoke a token and print its replacement")
    t_rotate.add_argument("name")
    t_rotate.add_argument("token_id", type=int)
    for p in (t_create, t_rotate):
        p.add_argument("--expires-days", type=int, help="days until it stops working")
    t_revoke = tokens_sub.add_parser("revoke", help="revoke a token (401 from now on)")
    t_revoke.add_argument("name")
    t_revoke.add_argument("token_id", type=int)
    for p in (t_list, t_create, t_rotate, t_revoke):
        p.set_defaults(func=_tokens)
