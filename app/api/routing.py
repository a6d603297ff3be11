"""The route class of every API router: authorisation before body errors, and the error
statuses a route can answer listed in its OpenAPI responses.

FastAPI reads and decodes a request body before it solves the dependencies, so a body that
is not JSON (``-d $'\\xff'``) or not readable multipart was answered before the role check:
an expert posting it to ``/users`` got ``400 bad_request`` (a status no route documented)
instead of 403. :class:`AppRoute` catches exactly those two failures of the body-reading
step, solves the route's dependencies without a body (which authenticates and checks the
role: 401/403 as for any other request), and then answers ``422 validation_error``.
"""

from __future__ import annotations

from collections.abc import Callable, Coroutine
from typing import Any

from fastapi import Request, Response
from fastapi.dependencies.utils import solve_dependencies
from fastapi.exceptions import RequestValidationError
from fastapi.routing import APIRoute
from starlette.exceptions import HTTPException as StarletteHTTPException

from app.schemas.common import ErrorRead

__all__ = ["AppRoute", "BODY_RESPONSES"]

BODY_RESPONSES: dict[int | str, dict[str, Any]] = {
    413: {"model": ErrorRead, "description": "request body too large"},
}


def _is_json_decode_error(exc: RequestValidationError) -> bool:
    errors = exc.errors()
    return bool(errors) and all(e.get("type") == "json_invalid" for e in errors)


class AppRoute(APIRoute):
    """An :class:`APIRoute` that authorises before it reports an unreadable body."""

    def __init__(self, path: str, endpoint: Callable[..., Any], **kwargs: Any) -> None:
        super().__init__(path, endpoint, **kwargs)
        if self.body_field is not None:  # any body can be refused by the size limit
            self.responses = {**BODY_RESPONSES, **self.responses}

    def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
        handler = super().get_route_handler()
        if self.body_field is None:
            return handler

        async def authorise_then_refuse_body(request: Request) -> Response:
            try:
                return await handler(request)
            except RequestValidationError as exc:
                if not _is_json_decode_error(exc):
                    raise
                await self._authorise(request)
                raise
            except StarletteHTTPException as exc:
                # FastAPI's answer to a body it could not read (undecodable JSON, broken
                # multipart); no endpoint of ours raises a 400 itself
                if exc.status_code != 400:
                    raise
                await self._authorise(request)
                raise RequestValidationError(
                    [{"type": "body_unreadable", "loc": ("body",),
                      "msg": f"the request body could not be read ({exc.detail})"}]
                ) from exc

        return authorise_then_refuse_body

    async def _authorise(self, request: Request) -> None:
        """Solve the dependencies without the body: raises Unauthorized/Forbidden as the
        request would have; the missing-body errors it collects are ignored."""
        await solve_dependencies(
            request=request,
            dependant=self.dependant,
            body=None,
            dependency_overrides_provider=self.dependency_overrides_provider,
            async_exit_stack=request.scope["fastapi_inner_astack"],
            embed_body_fields=self._embed_body_fields,
        )
