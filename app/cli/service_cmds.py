"""``motionstyle serve``, ``motionstyle db upgrade|downgrade``, ``motionstyle users create``."""

from __future__ import annotations

import argparse
import logging
import sys

from app.models.users import ROLES
from app.settings import get_settings

logger = logging.getLogger(__name__)


LOG_FORMAT = "%(asctime)s %(levelname)s %(name)s request_id=%(request_id)s %(message)s"


def _log_request_ids() -> None:
    """Put the request id on every log line written while serving."""
    from app.main import RequestIdFilter

    for handler in logging.getLogger().handlers:
        handler.addFilter(RequestIdFilter())
        handler.setFormatter(logging.Formatter(LOG_FORMAT))


def _serve(args: argparse.Namespace) -> int:
    import uvicorn

    from app.main import create_app
    from app.migrate import migrate

    _log_request_ids()
    settings = get_settings()
    if args.host:
        settings = settings.model_copy(update={"host": args.host})
    if args.port:
        settings = settings.model_copy(update={"port": args.port})
    if settings.is_sqlite:
        settings.var_dir.mkdir(parents=True, exist_ok=True)
    migrate(settings.resolved_database_url)
    logger.info(
        "serving on http://%s:%d (database %s)",
        settings.host,
        settings.port,
        "SQLite" if settings.is_sqlite else "PostgreSQL",
    )
    uvicorn.run(
        create_app(settings),
        host=settings.host,
        port=settings.port,
        log_level="info",
        access_log=False,  # the app writes its own access lines with request ids
    )
    return 0


def _db_upgrade(args: argparse.Namespace) -> int:
    from app.migrate import migrate

    migrate(get_settings().resolved_database_url, args.revision)
    return 0


def _db_downgrade(args: argparse.Namespace) -> int:
    from app.migrate import downgrade

    downgrade(get_settings().resolved_database_url, args.revision)
    return 0


def _users_create(args: argparse.Namespace) -> int:
    from app.db import build_session_factory, engine_from_settings
    from app.errors import AppError
    from app.migrate import migrate
    from app.services.users import create_user

    settings = get_settings()
    migrate(settings.resolved_database_url)
    engine = engine_from_settings(settings)
    try:
        with build_session_factory(engine)() as session:
            try:
                user, token = create_user(session, args.name, args.role)
            except AppError as exc:
                print(f"motionstyle users create: error: {exc.detail}", file=sys.stderr)
                return 1
    finally:
        engine.dispose()
    print(f"created {user.role} {user.name!r} (id {user.id})")
    print(f"token (shown only now): {token}")
    print(f"login link: http://{settings.host}:{settings.port}/#login={token}")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    serve = subparsers.add_parser("serve", help="run the web service (UI + API)")
    serve.add_argument("--host", help="bind address (default from settings: 127.0.0.1)")
    serve.add_argument("--port", type=int, help="port (default from settings: 8000)")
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
