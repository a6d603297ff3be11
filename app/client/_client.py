"""The synchronous client (see :mod:`app.client`)."""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import IO, Any, TypeVar

import httpx
from pydantic import BaseModel

from app import __version__
from app.client.errors import ApiError, JobFailed, NetworkError, RequestTimeout, WaitTimeout
from app.schemas.blends import BlendList, BlendRead
from app.schemas.evaluations import EvaluationList, EvaluationRead
from app.schemas.fragments import FragmentList, FragmentRead
from app.schemas.jobs import JobList, JobRead
from app.schemas.labels import LabelList, LabelRead, NextItemRead
from app.schemas.matching import ClusterList
from app.schemas.models import CurveRead, ModelList, ModelRead
from app.schemas.takes import MotionView, TakeList, TakeRead
from app.schemas.transfers import TransferCreated, TransferList, TransferRead
from app.schemas.users import UserCreated, UserRead
from app.style.vocabulary import ALPHA_RANGE, FACTORS

__all__ = ["API_PREFIX", "DEFAULT_TIMEOUT_S", "TERMINAL_STATUSES", "Client", "Effort"]

API_PREFIX = "/api/v1"
DEFAULT_TIMEOUT_S = 30.0
TERMINAL_STATUSES = frozenset({"succeeded", "failed", "cancelled"})
#: A target Effort: ``(flow, weight, time)`` or a mapping with those keys, each in [-3, 3].
Effort = Sequence[float] | Mapping[str, float]
BvhSource = str | bytes | os.PathLike[str] | IO[bytes]
M = TypeVar("M", bound=BaseModel)


def _effort(value: Effort) -> dict[str, float]:
    if isinstance(value, Mapping):
        return {k: float(value[k]) for k in FACTORS}
    return {k: float(v) for k, v in zip(FACTORS, value, strict=True)}


def _bvh_bytes(source: BvhSource) -> tuple[bytes, str | None]:
    """The file's bytes and its file name (None for text or bytes given directly)."""
    if isinstance(source, bytes):
        return source, None
    if isinstance(source, str) and (
        "\n" in source or source.lstrip("\ufeff \t\r").startswith("HIERARCHY")
    ):
        return source.encode(), None
    if isinstance(source, str | os.PathLike):
        path = Path(source)
        return path.read_bytes(), path.name
    data = source.read()
    return data, Path(getattr(source, "name", "") or "").name or None


def _job_id(job: JobRead | TransferCreated | int) -> int:
    if isinstance(job, TransferCreated):
        return job.job.id
    return job.id if isinstance(job, JobRead) else int(job)


def _params(**values: Any) -> dict[str, Any]:
    return {k: v for k, v in values.items() if v is not None}


class Client:
    """A typed client of the motionstyle REST API, signed in with an API token.

    ``base_url`` is the server (``http://127.0.0.1:8000``) or its API root (ending in
    ``/api/v1``). ``timeout`` bounds each HTTP request in seconds (:class:`RequestTimeout`
    beyond it); waiting for a job has its own timeout (:meth:`wait`). Use it as a context
    manager, or call :meth:`close`. Answers come back as the service's own read models
    (``app.schemas``: ``TakeRead``, ``JobRead``, ``TransferRead``, ...); a non-2xx answer
    raises :class:`ApiError` with the server's ``code`` and ``detail``.
    """

    def __init__(
        self,
        base_url: str,
        token: str,
        *,
        timeout: float = DEFAULT_TIMEOUT_S,
        transport: httpx.BaseTransport | None = None,
    ) -> None:
        root = base_url.rstrip("/")
        if not root.endswith(API_PREFIX):
            root += API_PREFIX
        self.base_url = root
        self._http = httpx.Client(
            base_url=root,
            headers={"Authorization": f"Bearer {token}",
                     "User-Agent": f"motionstyle-client/{__version__}"},
            timeout=timeout,
            transport=transport,
        )

    # -- plumbing ---------------------------------------------------------------------------

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def close(self) -> None:
        self._http.close()

    def request(
        self, method: str, path: str, *, idempotency_key: str | None = None, **kwargs: Any
    ) -> httpx.Response:
        """Send one request (``path`` relative to ``/api/v1``); the 2xx answer or an error."""
        if idempotency_key is not None:
            kwargs["headers"] = {**kwargs.get("headers", {}), "Idempotency-Key": idempotency_key}
        try:
            response = self._http.request(method, path, **kwargs)
        except httpx.TimeoutException as exc:
            raise RequestTimeout(
                f"{method} {self.base_url}{path}: no answer within {self._http.timeout.read} s"
            ) from exc
        except httpx.TransportError as exc:
            raise NetworkError(f"{method} {self.base_url}{path}: {exc}") from exc
        if response.is_success:
            return response
        raise _api_error(response)

    def _get(self, model: type[M], path: str, **params: Any) -> M:
        return model.model_validate(self.request("GET", path, params=_params(**params)).json())

    def _post(self, model: type[M], path: str, body: Any = None, **kwargs: Any) -> M:
        return model.model_validate(self.request("POST", path, json=body, **kwargs).json())

    # -- who am I ---------------------------------------------------------------------------

    def me(self) -> UserRead:
        """The signed-in user (401 ``unauthorized`` for a bad token)."""
        return self._get(UserRead, "/auth/me")

    def create_user(self, name: str, role: str) -> UserCreated:
        """Admins: a new account; its ``token`` is shown only in this answer."""
        return self._post(UserCreated, "/users", {"name": name, "role": role})

    # -- takes and fragments ----------------------------------------------------------------

    def upload_take(
        self,
        source: BvhSource,
        *,
        name: str | None = None,
        performer: str = "",
        description: str = "",
        filename: str | None = None,
    ) -> TakeRead:
        """Upload a BVH take (admins and clients): a path, BVH text (a ``str`` that starts
        with ``HIERARCHY`` or has a line break), bytes or a binary file object. Without
        ``name`` the server names the take after the file."""
        data, file_name = _bvh_bytes(source)
        form = {"performer": performer, "description": description}
        if name is not None:
            form["name"] = name
        files = {"file": (filename or file_name or "take.bvh", data, "text/plain")}
        response = self.request("POST", "/takes", files=files, data=form)
        return TakeRead.model_validate(response.json())

    def list_takes(
        self, *, performer: str | None = None, source: str | None = None,
        q: str | None = None, skeleton_id: int | None = None, limit: int = 50, offset: int = 0,
    ) -> TakeList:
        return self._get(TakeList, "/takes", performer=performer, source=source, q=q,
                         skeleton_id=skeleton_id, limit=limit, offset=offset)

    def get_take(self, take_id: int) -> TakeRead:
        return self._get(TakeRead, f"/takes/{take_id}")

    def take_bvh(self, take_id: int) -> bytes:
        """The take's BVH file byte for byte."""
        return self.request("GET", f"/takes/{take_id}/bvh").content

    def take_motion(
        self, take_id: int, *, start: int | None = None, end: int | None = None
    ) -> MotionView:
        """World joint positions of the take, or of frames ``[start, end)``."""
        return self._get(MotionView, f"/takes/{take_id}/motion", start=start, end=end)

    def create_fragment(
        self, take_id: int, start: int | None, end: int | None, action: str, *,
        whole: bool = False,
    ) -> FragmentRead:
        """Admins: frames ``[start, end)`` of a take as a fragment named ``action``
        (``start = end = None, whole=True`` for the whole take)."""
        body: dict[str, Any] = {"action": action}
        if whole:
            body["whole"] = True
        else:
            body.update(start=start, end=end)
        return self._post(FragmentRead, f"/takes/{take_id}/fragments", body)

    def list_fragments(
        self, *, take_id: int | None = None, action: str | None = None,
        cluster: int | None = None, limit: int = 50, offset: int = 0,
    ) -> FragmentList:
        return self._get(FragmentList, "/fragments", take_id=take_id, action=action,
                         cluster=cluster, limit=limit, offset=offset)

    def get_fragment(self, fragment_id: int) -> FragmentRead:
        return self._get(FragmentRead, f"/fragments/{fragment_id}")

    # -- matching, blends -------------------------------------------------------------------

    def run_matching(
        self, n_clusters: int | None = None, *, idempotency_key: str | None = None
    ) -> JobRead:
        """Admins: queue content matching and clustering of every fragment."""
        return self._post(JobRead, "/matching", {"n_clusters": n_clusters},
                          idempotency_key=idempotency_key)

    def clusters(self, *, limit: int = 50, offset: int = 0) -> ClusterList:
        return self._get(ClusterList, "/clusters", limit=limit, offset=offset)

    def generate_blends(
        self, count: int = 20, *, alpha_min: float = ALPHA_RANGE[0],
        alpha_max: float = ALPHA_RANGE[1], seed: int = 0, pair: tuple[int, int] | None = None,
        idempotency_key: str | None = None,
    ) -> JobRead:
        """Admins: queue ``count`` blends of matched pairs (or of one fragment ``pair``)."""
        body: dict[str, Any] = {"count": count, "alpha_min": alpha_min,
                                "alpha_max": alpha_max, "seed": seed}
        if pair is not None:
            body.update(fragment_i=pair[0], fragment_j=pair[1])
        return self._post(JobRead, "/blends/generate", body, idempotency_key=idempotency_key)

    def list_blends(
        self, *, fragment_id: int | None = None, flagged: bool | None = None,
        limit: int = 50, offset: int = 0,
    ) -> BlendList:
        return self._get(BlendList, "/blends", fragment_id=fragment_id, flagged=flagged,
                         limit=limit, offset=offset)

    def get_blend(self, blend_id: int) -> BlendRead:
        return self._get(BlendRead, f"/blends/{blend_id}")

    # -- labels -----------------------------------------------------------------------------

    def next_item(self, *, with_estimate: bool = False) -> NextItemRead | None:
        """Experts and admins: the next item to label, None when the queue is empty."""
        response = self.request("GET", "/labels/next", params={"with_estimate": with_estimate})
        return None if response.status_code == 204 else NextItemRead.model_validate(
            response.json())

    def submit_label(
        self, item_type: str, item_id: int, effort: Effort, *, time_spent_s: float | None = None
    ) -> LabelRead:
        """Rate a fragment or blend (again: revises one's earlier rating)."""
        body: dict[str, Any] = {"item_type": item_type, "item_id": item_id, **_effort(effort)}
        if time_spent_s is not None:
            body["time_spent_s"] = time_spent_s
        return self._post(LabelRead, "/labels", body)

    def update_label(
        self, label_id: int, effort: Effort, *, if_version: int | None = None
    ) -> LabelRead:
        """Revise one's label; with ``if_version`` 409 ``version_mismatch`` if it changed."""
        headers = {} if if_version is None else {"If-Match": str(if_version)}
        response = self.request("PUT", f"/labels/{label_id}", json=_effort(effort),
                                headers=headers)
        return LabelRead.model_validate(response.json())

    def delete_label(self, label_id: int) -> None:
        self.request("DELETE", f"/labels/{label_id}")

    def list_labels(
        self, *, item_type: str | None = None, item_id: int | None = None,
        annotator_id: int | None = None, source: str | None = None,
        limit: int = 50, offset: int = 0,
    ) -> LabelList:
        """Experts see their own labels, admins everyone's."""
        return self._get(LabelList, "/labels", item_type=item_type, item_id=item_id,
                         annotator_id=annotator_id, source=source, limit=limit, offset=offset)

    # -- models and evaluations -------------------------------------------------------------

    def train_model(self, kind: str = "krr", *, idempotency_key: str | None = None) -> JobRead:
        """Admins: queue training of a ``krr``, ``svr``, ``ridge`` or ``linear`` model."""
        return self._post(JobRead, "/models/train", {"kind": kind},
                          idempotency_key=idempotency_key)

    def list_models(
        self, *, kind: str | None = None, active: bool | None = None,
        limit: int = 50, offset: int = 0,
    ) -> ModelList:
        return self._get(ModelList, "/models", kind=kind, active=active, limit=limit,
                         offset=offset)

    def get_model(self, model_id: int) -> ModelRead:
        return self._get(ModelRead, f"/models/{model_id}")

    def active_model(self) -> ModelRead | None:
        """The model transfers use, None before one is trained."""
        items = self.list_models(active=True, limit=1).items
        return items[0] if items else None

    def activate_model(self, model_id: int) -> ModelRead:
        return self._post(ModelRead, f"/models/{model_id}/activate")

    def model_curve(
        self, model_id: int, fragment_i: int, fragment_j: int, *, points: int = 31
    ) -> CurveRead:
        return self._get(CurveRead, f"/models/{model_id}/curve", fragment_i=fragment_i,
                         fragment_j=fragment_j, points=points)

    def run_evaluation(
        self, *, splits: int = 500, test_size: int = 20, seed: int = 0,
        idempotency_key: str | None = None,
    ) -> JobRead:
        return self._post(JobRead, "/evaluations",
                          {"splits": splits, "test_size": test_size, "seed": seed},
                          idempotency_key=idempotency_key)

    def list_evaluations(self, *, limit: int = 50, offset: int = 0) -> EvaluationList:
        return self._get(EvaluationList, "/evaluations", limit=limit, offset=offset)

    def get_evaluation(self, evaluation_id: int) -> EvaluationRead:
        return self._get(EvaluationRead, f"/evaluations/{evaluation_id}")

    # -- transfers --------------------------------------------------------------------------

    def start_transfer(
        self,
        take_id: int,
        target: Effort | None = None,
        *,
        keyframes: Sequence[tuple[float, Effort]] | None = None,
        clip_to_reach: bool = False,
        idempotency_key: str | None = None,
    ) -> TransferCreated:
        """Clients and admins: restyle a take toward ``target`` ``(flow, weight, time)``, or
        along ``keyframes`` ``[(time_s, (flow, weight, time)), ...]``. Returns the queued
        ``transfer`` and its ``job`` (pass the result to :meth:`wait`)."""
        body: dict[str, Any] = {"take_id": take_id, "clip_to_reach": clip_to_reach}
        if target is not None:
            body["target"] = _effort(target)
        if keyframes is not None:
            body["keyframes"] = [{"time_s": float(t), **_effort(e)} for t, e in keyframes]
        return self._post(TransferCreated, "/transfers", body, idempotency_key=idempotency_key)

    def list_transfers(
        self, *, take_id: int | None = None, limit: int = 50, offset: int = 0
    ) -> TransferList:
        return self._get(TransferList, "/transfers", take_id=take_id, limit=limit,
                         offset=offset)

    def get_transfer(self, transfer: TransferCreated | TransferRead | int) -> TransferRead:
        return self._get(TransferRead, f"/transfers/{_transfer_id(transfer)}")

    def transfer_bvh(self, transfer: TransferCreated | TransferRead | int) -> bytes:
        """The restyled take as BVH bytes (409 ``conflict`` until the transfer is done)."""
        return self.request("GET", f"/transfers/{_transfer_id(transfer)}/bvh").content

    def download_transfer(
        self, transfer: TransferCreated | TransferRead | int, path: str | os.PathLike[str]
    ) -> Path:
        """Write the restyled take's BVH to ``path``; returns the path."""
        out = Path(path)
        out.write_bytes(self.transfer_bvh(transfer))
        return out

    def wait_transfer(
        self, transfer: TransferCreated | TransferRead | int, *, timeout: float = 600.0,
        poll_interval: float = 0.5, on_progress: Callable[[JobRead], object] | None = None,
    ) -> TransferRead:
        """:meth:`wait` for the transfer's job, then the finished transfer (with its report)."""
        read = transfer if isinstance(transfer, TransferRead) else self.get_transfer(transfer)
        if read.job_id is not None:
            self.wait(read.job_id, timeout=timeout, poll_interval=poll_interval,
                      on_progress=on_progress)
        return self.get_transfer(read.id)

    # -- jobs -------------------------------------------------------------------------------

    def get_job(self, job: JobRead | TransferCreated | int) -> JobRead:
        return self._get(JobRead, f"/jobs/{_job_id(job)}")

    def list_jobs(
        self, *, status: str | None = None, kind: str | None = None,
        limit: int = 50, offset: int = 0,
    ) -> JobList:
        """Admins see every job, other users their own."""
        return self._get(JobList, "/jobs", status=status, kind=kind, limit=limit, offset=offset)

    def cancel_job(self, job: JobRead | TransferCreated | int) -> JobRead:
        return self._post(JobRead, f"/jobs/{_job_id(job)}/cancel")

    def wait(
        self,
        job: JobRead | TransferCreated | int,
        *,
        timeout: float = 600.0,
        poll_interval: float = 0.5,
        on_progress: Callable[[JobRead], object] | None = None,
    ) -> JobRead:
        """Poll ``GET /jobs/{id}`` until the job finishes; return it when it succeeded.

        ``on_progress(job)`` is called with the first state seen and again whenever the
        status, progress or message changes, the finished state included. Raises
        :class:`JobFailed` when the job ends ``failed`` or ``cancelled``, and
        :class:`WaitTimeout` when it is still unfinished after ``timeout`` seconds (the job
        goes on running; call ``wait`` again or :meth:`cancel_job`).
        """
        job_id = _job_id(job)
        deadline = time.monotonic() + timeout
        seen: tuple[str, float, str] | None = None
        while True:
            current = self.get_job(job_id)
            state = (current.status, current.progress, current.message)
            if on_progress is not None and state != seen:
                on_progress(current)
            seen = state
            if current.status in TERMINAL_STATUSES:
                if current.status != "succeeded":
                    raise JobFailed(current)
                return current
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise WaitTimeout(current, timeout)
            time.sleep(min(poll_interval, remaining))


def _transfer_id(transfer: TransferCreated | TransferRead | int) -> int:
    if isinstance(transfer, TransferCreated):
        return transfer.transfer.id
    return transfer.id if isinstance(transfer, TransferRead) else int(transfer)


def _api_error(response: httpx.Response) -> ApiError:
    body: Any = None
    try:
        body = response.json()
    except ValueError:
        pass
    if isinstance(body, dict) and isinstance(body.get("code"), str):
        code, detail = body["code"], str(body.get("detail", ""))
    else:
        code, detail = f"http_{response.status_code}", response.text[:500]
    request = response.request
    return ApiError(response.status_code, code, detail, method=request.method,
                    url=str(request.url), body=body)
