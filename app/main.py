"""The FastAPI application: routers under ``/api/v1``, error handlers, lifespan, static UI.

``create_app(settings)`` builds everything; nothing connects at import time. The lifespan
builds the engine and session factory, migrates the embedded SQLite database, creates the
first admin on an empty users table (logging a one-time login link for it), seeds the demo corpus
and starts the in-process worker when the settings ask for them.
"""

from __future__ import annotations

import contextvars
import gc
import json
import logging
import time
import uuid
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Any

from anyio import to_thread
from fastapi import FastAPI
from fastapi.staticfiles import StaticFiles
from sqlalchemy.orm import Session, sessionmaker
from starlette.exceptions import HTTPException as StarletteHTTPException

from app import __version__
from app.api.errors import install_exception_handlers
from app.api.headers import SecurityHeadersMiddleware
from app.api.routes import (
    anchors,
    auth,
    blends,
    dataset,
    evaluations,
    fragments,
    health,
    jobs,
    labels,
    library,
    matching,
    project,
    takes,
    trained_models,
    transfers,
    users,
    workers,
)
from app.db import build_session_factory, engine_from_settings
from app.settings import Settings, get_settings

logger = logging.getLogger(__name__)
access_logger = logging.getLogger("motionstyle.access")

API_PREFIX = "/api/v1"
#: The route modules whose ``router`` is served under ``API_PREFIX``, in inclusion order.
API_ROUTES = (
    auth, users, project, anchors, takes, fragments, labels, matching, blends, trained_models,
    evaluations, transfers, dataset, library, jobs, workers,
)  # fmt: skip
#: Their names under ``app.api.routes``, for tests that walk every route.
ROUTE_MODULES = tuple(m.__name__.rpartition(".")[2] for m in API_ROUTES)
REQUEST_ID_HEADER = "x-request-id"
# Sync endpoints run on this many threads. The work is mostly Python (GIL-bound), so a few
# threads overlap the database waits; many threads only queue on the GIL, where a request
# needing more CPU is preempted again and again (long latency tails). Keep it at or below
# the connection pool size (app.db: 40).
THREAD_POOL_SIZE = 12
MULTIPART_OVERHEAD_BYTES = 64 * 1024  # form fields and part headers around the file
request_id_var: contextvars.ContextVar[str] = contextvars.ContextVar("request_id", default="-")


class RequestIdFilter(logging.Filter):
    """Adds ``record.request_id`` (``-`` outside a request) for log formats that use it."""

    def filter(self, record: logging.LogRecord) -> bool:
        record.request_id = request_id_var.get()
        return True


class RequestContextMiddleware:
    """Pure ASGI middleware: a request id per request (``X-Request-ID`` in and out) and one
    ``key=value`` access-log line per answered request."""

    def __init__(self, app: Any) -> None:
        self.app = app

    async def __call__(self, scope: dict, receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        incoming = dict(scope.get("headers") or []).get(REQUEST_ID_HEADER.encode())
        request_id = _clean_request_id(incoming) or uuid.uuid4().hex
        token = request_id_var.set(request_id)
        started = time.perf_counter()
        status = {"code": 500}

        async def send_with_id(message: dict) -> None:
            if message["type"] == "http.response.start":
                status["code"] = message["status"]
                headers = list(message.get("headers", []))
                headers.append((REQUEST_ID_HEADER.encode(), request_id.encode()))
                message = {**message, "headers": headers}
            await send(message)

        try:
            await self.app(scope, receive, send_with_id)
        finally:
            duration_ms = (time.perf_counter() - started) * 1000.0
            access_logger.info(
                "request_id=%s method=%s path=%s status=%d duration_ms=%.1f",
                request_id,
                scope.get("method", "-"),
                scope.get("path", "-"),
                status["code"],
                duration_ms,
            )
            request_id_var.reset(token)


class BodySizeLimitMiddleware:
    """Refuse request bodies above ``max_bytes`` with 413 while they stream in.

    A declared ``Content-Length`` above the limit is refused before reading; otherwise the
    byte count is checked chunk by chunk and reading stops at the limit.
    """

    def __init__(self, app: Any, max_bytes: int) -> None:
        self.app = app
        self.max_bytes = max_bytes

    async def __call__(self, scope: dict, receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        limit = self.max_bytes
        declared = dict(scope.get("headers") or []).get(b"content-length")
        if declared is not None and declared.isdigit() and int(declared) > limit:
            await _send_too_large(send, limit)
            return
        received = 0

        async def capped_receive() -> dict:
            nonlocal received
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > limit:
                    raise StarletteHTTPException(
                        413, f"the request body is larger than the limit of {limit} bytes"
                    )
            return message

        await self.app(scope, capped_receive, send)


async def _send_too_large(send: Any, limit: int) -> None:
    body = json.dumps(
        {
            "code": "payload_too_large",
            "detail": f"the request body is larger than the limit of {limit} bytes",
        }
    ).encode()
    await send(
        {
            "type": "http.response.start",
            "status": 413,
            "headers": [
                (b"content-type", b"application/json"),
                (b"content-length", str(len(body)).encode()),
                (b"connection", b"close"),
            ],
        }
    )
    await send({"type": "http.response.body", "body": body})


def _clean_request_id(raw: bytes | None) -> str | None:
    if not raw:
        return None
    value = raw.decode("latin-1")[:64]
    return value if value.replace("-", "").replace("_", "").isalnum() else None


def login_link(settings: Settings, code: str) -> str:
    """The browser link that logs in with the one-time ``code`` (the page reads ``#login=``)."""
    return f"http://{settings.host}:{settings.port}/#login={code}"


def _announce_first_admin(factory: sessionmaker[Session], settings: Settings) -> None:
    from app.services.users import ensure_first_admin

    with factory() as session:
        created = ensure_first_admin(
            session, secret=settings.secret, code_ttl_s=settings.login_code_ttl_s
        )
    if created is None:
        return
    user, row, code = created
    logger.warning(
        "created the first admin account %r. One-time login link: %s (works once, until %s) "
        "- a new link: `motionstyle users login-code %s`; API tokens: "
        "`motionstyle users tokens create %s`",
        user.name,
        login_link(settings, code),
        row.expires_at.isoformat(timespec="seconds"),
        user.name,
        user.name,
    )


def _seed_demo(factory: sessionmaker[Session], settings: Settings) -> None:
    from app.services.demo import seed_demo_if_empty

    try:
        seed_demo_if_empty(factory, settings)
    except Exception:  # noqa: BLE001 - the service must start even when seeding fails
        logger.exception("seeding the demo corpus failed; the service starts without it")


def start_once(settings: Settings) -> None:
    """What a deployment does once before its web server processes start (``motionstyle
    serve --processes N``): migrate, create and announce the first admin, seed the demo.
    Each process's app is then built with ``bootstrap_admin=False`` and no demo seeding, so
    the processes do not race each other for them."""
    from app.migrate import migrate

    migrate(settings.resolved_database_url)
    engine = engine_from_settings(settings)
    try:
        factory = build_session_factory(engine)
        _announce_first_admin(factory, settings)
        if settings.seed_demo:
            _seed_demo(factory, settings)
    finally:
        engine.dispose()


def _start_worker(factory: sessionmaker[Session], settings: Settings) -> Any | None:
    from worker.inprocess import start_in_process_worker

    return start_in_process_worker(factory, settings)


def _freeze_startup_heap() -> None:
    """Collect once, then move every object alive after start-up out of the collector's
    reach (``gc.freeze``).

    The service imports numpy, numba, scikit-learn and SQLAlchemy: a full (generation 2)
    collection of that heap took about 140 ms on a 2-core machine, holding the GIL on
    whichever request thread happened to trigger it. Objects created later are collected
    as usual.
    """
    gc.collect()
    gc.freeze()


def _include_routers(app: FastAPI) -> None:
    for module in API_ROUTES:
        app.include_router(module.router, prefix=API_PREFIX)


def _mount_frontend(app: FastAPI, settings: Settings) -> None:
    frontend = Path(settings.frontend_dir)
    three = frontend / "node_modules" / "three"
    if (three / "examples" / "jsm").is_dir():
        # three.js's add-ons (OrbitControls); mounted first, as /vendor/three would match
        addons = StaticFiles(directory=three / "examples" / "jsm")
        app.mount("/vendor/three/addons", addons, name="three-addons")
    if (three / "build").is_dir():
        app.mount("/vendor/three", StaticFiles(directory=three / "build"), name="three")
    if (frontend / "index.html").is_file():
        app.mount("/", StaticFiles(directory=frontend, html=True), name="frontend")
    else:
        logger.info("no front end at %s; serving the API only", frontend)


def create_app(
    settings: Settings | None = None,
    *,
    session_factory: sessionmaker[Session] | None = None,
    bootstrap_admin: bool = True,
) -> FastAPI:
    """Build the application.

    Parameters
    ----------
    settings
        Configuration; defaults to ``get_settings()``.
    session_factory
        An existing session factory (tests share one engine). When given, the lifespan
        neither migrates nor disposes of its engine.
    bootstrap_admin
        Create the first admin on an empty users table (tests turn this off).
    """
    settings = settings or get_settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        engine = None
        factory = session_factory
        if factory is None:
            engine = engine_from_settings(settings)
            if settings.is_sqlite:
                from app.migrate import migrate

                migrate(settings.resolved_database_url)
            factory = build_session_factory(engine)
        app.state.session_factory = factory
        to_thread.current_default_thread_limiter().total_tokens = THREAD_POOL_SIZE
        if bootstrap_admin:
            _announce_first_admin(factory, settings)
        if settings.seed_demo:
            _seed_demo(factory, settings)
        worker = _start_worker(factory, settings) if settings.in_process_worker else None
        _freeze_startup_heap()
        try:
            yield
        finally:
            if worker is not None:
                worker.stop()
            if engine is not None:
                engine.dispose()

    app = FastAPI(
        title="motionstyle",
        version=__version__,
        description="Annotate motion-capture fragments and blends with Laban Effort ratings, "
        "train style models and restyle motion.",
        openapi_url=f"{API_PREFIX}/openapi.json",
        docs_url="/docs",
        redoc_url=None,
        lifespan=lifespan,
    )
    app.state.settings = settings
    if session_factory is not None:
        app.state.session_factory = session_factory
    install_exception_handlers(app)
    app.add_middleware(
        BodySizeLimitMiddleware, max_bytes=settings.max_upload_bytes + MULTIPART_OVERHEAD_BYTES
    )
    app.add_middleware(SecurityHeadersMiddleware, frontend_dir=settings.frontend_dir)
    app.add_middleware(RequestContextMiddleware)
    app.include_router(health.router)
    _include_routers(app)
    _mount_frontend(app, settings)
    return app
