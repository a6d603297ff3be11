"""Domain exceptions raised by services. Imports nothing from FastAPI.

``app/api/errors.py`` maps each to an HTTP status once, with the body
``{"code": ..., "detail": ...}``.
"""

from __future__ import annotations


class AppError(Exception):
    """Base of every error a service raises on purpose."""

    code = "error"

    def __init__(self, detail: str, *, code: str | None = None) -> None:
        super().__init__(detail)
        self.detail = detail
        if code is not None:
            self.code = code


class NotFound(AppError):
    code = "not_found"


class Conflict(AppError):
    code = "conflict"


class InvalidInput(AppError):
    code = "invalid_input"


class PayloadTooLarge(AppError):
    code = "payload_too_large"


class Unauthorized(AppError):
    code = "unauthorized"


class Forbidden(AppError):
    code = "forbidden"
