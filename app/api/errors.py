"""Map exceptions to HTTP answers once. Every non-2xx body is ``{"code", "detail"}``."""

from __future__ import annotations

import logging
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from sqlalchemy.exc import DataError, DBAPIError, IntegrityError
from starlette.exceptions import HTTPException as StarletteHTTPException

from app.errors import (
    AppError,
    Conflict,
    Forbidden,
    InvalidInput,
    NotFound,
    PayloadTooLarge,
    Unauthorized,
)

logger = logging.getLogger(__name__)

STATUS_BY_ERROR: dict[type[AppError], int] = {
    NotFound: 404,
    Conflict: 409,
    InvalidInput: 422,
    PayloadTooLarge: 413,
    Unauthorized: 401,
    Forbidden: 403,
}
CODE_BY_STATUS = {
    400: "bad_request",
    401: "unauthorized",
    403: "forbidden",
    404: "not_found",
    405: "method_not_allowed",
    406: "not_acceptable",
    409: "conflict",
    413: "payload_too_large",
    415: "unsupported_media_type",
    422: "invalid_input",
    429: "too_many_requests",
    503: "unavailable",
}


def error_body(code: str, detail: str) -> dict[str, str]:
    return {"code": code, "detail": detail}


def status_for(exc: AppError) -> int:
    for cls in type(exc).__mro__:
        if cls in STATUS_BY_ERROR:
            return STATUS_BY_ERROR[cls]
    return 400


def _json(status: int, code: str, detail: str, headers: dict[str, str] | None = None):
    return JSONResponse(error_body(code, detail), status_code=status, headers=headers)


def format_validation_errors(exc: RequestValidationError) -> str:
    """``"body.flow: Input should be less than or equal to 3; query.limit: ..."``."""
    parts = []
    for err in exc.errors():
        loc = ".".join(str(p) for p in err.get("loc", ()))
        msg = str(err.get("msg", "invalid value"))
        parts.append(f"{loc}: {msg}" if loc else msg)
    return "; ".join(parts) or "invalid request"


async def _app_error(_request: Request, exc: AppError) -> JSONResponse:
    status = status_for(exc)
    headers = {"WWW-Authenticate": "Bearer"} if status == 401 else None
    return _json(status, exc.code, exc.detail, headers)


async def _motion_error(_request: Request, exc: Exception) -> JSONResponse:
    return _json(422, "invalid_motion", str(exc))


async def _validation_error(_request: Request, exc: RequestValidationError) -> JSONResponse:
    return _json(422, "validation_error", format_validation_errors(exc))


async def _http_error(_request: Request, exc: StarletteHTTPException) -> JSONResponse:
    code = CODE_BY_STATUS.get(exc.status_code, "error")
    detail = exc.detail if isinstance(exc.detail, str) else str(exc.detail)
    return _json(exc.status_code, code, detail, getattr(exc, "headers", None))


async def _integrity_error(request: Request, exc: IntegrityError) -> JSONResponse:
    logger.warning("integrity error on %s %s: %s", request.method, request.url.path, exc.orig)
    return _json(409, "conflict", "the request conflicts with stored data")


async def _data_error(request: Request, exc: DataError) -> JSONResponse:
    logger.warning("data error on %s %s: %s", request.method, request.url.path, exc.orig)
    return _json(422, "invalid_input", "a value is out of range for the database")


async def _database_error(request: Request, exc: DBAPIError) -> JSONResponse:
    logger.error("database error on %s %s", request.method, request.url.path, exc_info=exc)
    return _json(503, "database_unavailable", "the database could not complete the request")


async def _unexpected(request: Request, exc: Exception) -> JSONResponse:
    logger.error("unhandled error on %s %s", request.method, request.url.path, exc_info=exc)
    return _json(500, "internal_error", "internal server error")


def install_exception_handlers(app: FastAPI) -> None:
    """Register every handler on ``app``."""
    handlers: list[tuple[type[Exception], Any]] = [(AppError, _app_error)]
    try:
        from app.motion.errors import MotionError
    except ImportError:  # pragma: no cover - the motion core is always present in releases
        logger.warning("app.motion.errors is missing; BVH errors will be reported as 500")
    else:
        handlers.append((MotionError, _motion_error))
    handlers += [
        (RequestValidationError, _validation_error),
        (StarletteHTTPException, _http_error),
        (IntegrityError, _integrity_error),
        (DataError, _data_error),
        (DBAPIError, _database_error),
        (Exception, _unexpected),
    ]
    for exc_type, handler in handlers:
        app.add_exception_handler(exc_type, handler)
