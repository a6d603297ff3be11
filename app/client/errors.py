"""What :class:`app.client.Client` raises; every one is a :class:`ClientError`."""

from __future__ import annotations

from typing import Any

from app.schemas.jobs import JobRead

__all__ = [
    "ApiError",
    "ClientError",
    "JobFailed",
    "NetworkError",
    "RequestTimeout",
    "WaitTimeout",
]


class ClientError(Exception):
    """Base of everything the client raises on purpose."""


class ApiError(ClientError):
    """The server answered with a non-2xx status.

    ``code`` and ``detail`` are the server's ``{"code", "detail"}`` body (for example 422
    ``validation_error`` / ``"body.flow: Input should be less than or equal to 3"``). An answer
    without that body (a proxy's error page) gets ``code = "http_<status>"`` and the start
    of its text as ``detail``.
    """

    def __init__(
        self, status: int, code: str, detail: str, *, method: str = "", url: str = "",
        body: Any = None,
    ) -> None:
        super().__init__(f"{status} {code}: {detail}")
        self.status = status
        self.code = code
        self.detail = detail
        self.method = method
        self.url = url
        self.body = body

    def __repr__(self) -> str:
        return f"ApiError(status={self.status}, code={self.code!r}, detail={self.detail!r})"


class NetworkError(ClientError):
    """The request did not get an answer: the server is unreachable or the connection broke.

    ``__cause__`` is the underlying ``httpx`` exception.
    """


class RequestTimeout(NetworkError, TimeoutError):
    """One HTTP request took longer than the client's ``timeout``."""


class JobFailed(ClientError):
    """A job that was waited on ended ``failed`` or ``cancelled``.

    ``job`` is its final :class:`~app.schemas.jobs.JobRead`; ``error`` and ``error_type``
    are the job's (``None`` for a cancelled job).
    """

    def __init__(self, job: JobRead) -> None:
        what = job.error or job.message or job.status
        kind = f" ({job.error_type})" if job.error_type else ""
        super().__init__(f"job {job.id} ({job.kind}) {job.status}{kind}: {what}")
        self.job = job
        self.status = job.status
        self.error = job.error
        self.error_type = job.error_type


class WaitTimeout(ClientError, TimeoutError):
    """:meth:`Client.wait` gave up before the job finished; the job keeps running.

    ``job`` is the last state seen.
    """

    def __init__(self, job: JobRead, timeout: float) -> None:
        super().__init__(
            f"job {job.id} ({job.kind}) still {job.status} at {job.progress:.0%} after "
            f"{timeout:g} s: {job.message}"
        )
        self.job = job
        self.timeout = timeout
