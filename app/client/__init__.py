"""A small typed Python client of the motionstyle REST API (``/api/v1``).

::

    from app.client import Client, JobFailed

    with Client("http://127.0.0.1:8000", token) as api:
        take = api.upload_take("walk.bvh", performer="ana")
        created = api.start_transfer(take.id, target=(1.5, -1.0, 2.0))
        api.wait(created, timeout=300, on_progress=lambda j: print(f"{j.progress:.0%}"))
        api.download_transfer(created, "walk-restyled.bvh")

Answers are the service's read models from ``app.schemas`` (pydantic). Every non-2xx answer
raises :class:`ApiError` (``status``, ``code``, ``detail``); a job that fails or is cancelled
while waited on raises :class:`JobFailed`; :class:`RequestTimeout` (one request) and
:class:`WaitTimeout` (waiting for a job) are both ``TimeoutError``; all are
:class:`ClientError`. Needs ``httpx`` (a dependency of the package).
"""

from app.client._client import API_PREFIX, TERMINAL_STATUSES, Client, Effort
from app.client.errors import (
    ApiError,
    ClientError,
    JobFailed,
    NetworkError,
    RequestTimeout,
    WaitTimeout,
)

__all__ = [
    "API_PREFIX",
    "TERMINAL_STATUSES",
    "ApiError",
    "Client",
    "ClientError",
    "Effort",
    "JobFailed",
    "NetworkError",
    "RequestTimeout",
    "WaitTimeout",
]
