"""Style transfers (sec. 7): restyle a stored take towards a target Effort or keyframes.

``create_transfer`` checks the request against the active model (which it pins in the job
payload, so a retry uses the same model), inserts the ``Transfer`` row and its job in one
transaction. ``run_transfer`` takes the transfer database of the model's labelled seed
fragments (Effort = expert mean, else estimate; content coefficients in the model's PCA
basis; SSDs from the stored content matches when complete) from
:func:`app.services.transfer_databases.model_database` (built once per process and model),
calls :func:`app.style.transfer.pipeline.transfer_style` on it (the offline
``motionstyle transfer`` makes the same two calls through ``restyle``), stores the output as
a new take (``source = "transfer"``) and the report on the transfer row.
"""

from __future__ import annotations

import logging
from typing import Any

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from app import access
from app.errors import Conflict, NotFound
from app.schemas.tasks import TransferPayload
from app.services.blends import json_ready
from app.services.job_types import TaskContext
from app.services.jobs import enqueue_job, find_job_result_row, scoped_key, status_from_job
from app.services.takes import (
    add_take_from_motion,
    get_readable_take,
    get_take,
    load_take_motion,
)
from app.services.trained_models import (
    active_model,
    get_model,
    load_model_artifact,
    model_skeleton_id,
)
from app.services.transfer_databases import model_database
from app.style.transfer.pipeline import transfer_style
from app.tables import Fragment, Job, Take, TrainedModel, Transfer, User

__all__ = [
    "TRANSFER_TASK",
    "check_take_fits_model",
    "create_transfer",
    "get_transfer",
    "list_transfers",
    "run_transfer",
    "transfer_bvh",
]

logger = logging.getLogger(__name__)

TRANSFER_TASK = "transfers.run"
TRANSFER_PRIORITY = 10  # a user is waiting for it
FPS_TOLERANCE = 1e-3


def check_take_fits_model(session: Session, take: Take, model: TrainedModel) -> None:
    """:class:`Conflict` unless ``take`` is on ``model``'s skeleton and frame rate."""
    hp = model.hyperparameters or {}
    if "skeleton_id" in hp and "fps" in hp:  # recorded at training: no artefact to unpickle
        skeleton_id, fps = int(hp["skeleton_id"]), float(hp["fps"])
    else:
        artifact = load_model_artifact(model)
        skeleton_id = model_skeleton_id(artifact)
        seed = session.get(Fragment, int(artifact.fragment_ids[0]))
        seed_take = session.get(Take, seed.take_id) if seed is not None else None
        fps = seed_take.fps if seed_take is not None else take.fps
    if int(take.skeleton_id) != skeleton_id:
        raise Conflict(
            f"take {take.id} is on skeleton {take.skeleton_id}, but the active model "
            f"{model.id} was trained on skeleton {skeleton_id}"
        )
    if abs(fps - take.fps) > FPS_TOLERANCE * take.fps:
        raise Conflict(
            f"take {take.id} has {take.fps:g} fps; the model's fragments have {fps:g} fps"
        )


def create_transfer(
    session: Session,
    *,
    take_id: int,
    target: dict[str, float] | None = None,
    keyframes: list[dict[str, float]] | None = None,
    clip_to_reach: bool = False,
    idempotency_key: str | None = None,
    user: User,
) -> tuple[Transfer, Job]:
    """Insert a queued transfer of a take ``user`` may read, and its job (one transaction,
    committed); returns both. ``user`` owns the transfer, its job and its result.

    ``clip_to_reach`` travels in the job payload (a retry runs with it too). Raises
    :class:`NotFound` for an unknown take, :class:`Conflict` when no model is active or the
    take is on another skeleton or frame rate than the model's fragments.
    """
    created_by_id = user.id
    idempotency_key = scoped_key(TRANSFER_TASK, created_by_id, idempotency_key)
    earlier = find_job_result_row(session, idempotency_key, Transfer)
    if earlier is not None:
        return earlier
    take = get_readable_take(session, take_id, user)  # another client's take: 404
    model = active_model(session)
    check_take_fits_model(session, take, model)
    row = Transfer(
        input_take_id=take.id,
        target=target,
        keyframes=keyframes,
        status="queued",
        created_by_id=created_by_id,
    )
    session.add(row)
    session.flush()
    job = enqueue_job(
        session,
        TRANSFER_TASK,
        TransferPayload.build(
            transfer_id=row.id, model_id=model.id, clip_to_reach=bool(clip_to_reach)
        ),
        priority=TRANSFER_PRIORITY,
        idempotency_key=idempotency_key,
        created_by_id=created_by_id,
    )
    row.job_id = job.id
    session.commit()
    return row, job


def run_transfer(ctx: TaskContext, payload: TransferPayload) -> dict:
    """Task ``transfers.run``. A re-run after success returns the stored result."""
    session = ctx.session
    row = session.get(Transfer, payload.transfer_id)
    if row is None:
        raise NotFound(f"transfer {payload.transfer_id} not found")
    if row.status == "succeeded" and row.result_take_id is not None:
        return {"transfer_id": row.id, "result_take_id": row.result_take_id, "reused": True}
    row.status = "running"
    model = get_model(session, payload.model_id)
    artifact = load_model_artifact(model)
    database = model_database(session, model, artifact, progress=ctx.progress)
    ctx.check_cancelled()
    Y = load_take_motion(session, row.input_take_id)
    keyframes = None
    target = None
    if row.keyframes:
        keyframes = [(k["time_s"], (k["flow"], k["weight"], k["time"])) for k in row.keyframes]
    else:
        target = (row.target["flow"], row.target["weight"], row.target["time"])

    def _progress(fraction: float, message: str) -> None:
        ctx.check_cancelled()
        ctx.progress(0.1 + 0.8 * fraction, message)

    result = transfer_style(
        Y, database, artifact.model, target, keyframes=keyframes,
        clip_to_reach=payload.clip_to_reach, progress=_progress,
    )
    unreachable = list(result.report.unreachable_snippets)
    if unreachable:
        logger.warning(
            "transfer %s: target out of reach of the database's blends in %d of %d snippets",
            row.id, len(unreachable), len(result.report.snippets),
        )
    take = get_take(session, row.input_take_id)
    out = add_take_from_motion(
        session,
        result.motion,
        name=f"{take.name} (transfer {row.id})",
        performer=take.performer,
        description=f"style transfer {row.id} of take {take.id} with model {model.id}",
        source="transfer",
        created_by_id=row.created_by_id,
    )
    report = json_ready(result.report.to_dict())
    report["model_id"] = model.id
    row.result_take_id = out.id
    row.report = report
    row.status = "succeeded"
    session.flush()
    return {"transfer_id": row.id, "result_take_id": out.id, "reused": False,
            "unreachable_snippets": unreachable, "warnings": list(result.report.warnings)}


def _read(session: Session, row: Transfer) -> dict[str, Any]:
    return {
        "id": row.id,
        "take_id": row.input_take_id,
        "status": status_from_job(session, row.status, row.job_id),
        "target": row.target,
        "keyframes": row.keyframes,
        "result_take_id": row.result_take_id,
        "job_id": row.job_id,
        "report": row.report,
        "created_at": row.created_at,
    }


def _own(session: Session, transfer_id: int, user: User) -> Transfer:
    """The transfer if ``user`` may read it (:func:`app.access.can_read_transfer`); another
    user's transfer is :class:`NotFound`, like a missing one."""
    row = session.get(Transfer, transfer_id)
    access.require(
        row is not None and access.can_read_transfer(user, row),
        f"transfer {transfer_id} not found",
    )
    return row


def get_transfer(session: Session, transfer_id: int, *, user: User) -> dict[str, Any]:
    """``TransferRead`` data of a transfer ``user`` may read (clients: their own)."""
    return _read(session, _own(session, transfer_id, user))


def list_transfers(
    session: Session,
    *,
    user: User,
    take_id: int | None = None,
    status: str | None = None,
    limit: int = 50,
    offset: int = 0,
) -> dict[str, Any]:
    """The transfers ``user`` may read (:func:`app.access.transfer_filter`), newest first."""
    conditions = [access.transfer_filter(user)]
    if take_id is not None:
        conditions.append(Transfer.input_take_id == take_id)
    if status is not None:
        conditions.append(Transfer.status == status)
    total = session.scalar(select(func.count()).select_from(Transfer).where(*conditions))
    rows = session.scalars(
        select(Transfer).where(*conditions).order_by(Transfer.id.desc()).limit(limit)
        .offset(offset)
    ).all()
    return {"items": [_read(session, r) for r in rows], "total": int(total or 0)}


def transfer_bvh(session: Session, transfer_id: int, *, user: User) -> tuple[str, bytes]:
    """(filename, BVH bytes) of the result of a transfer ``user`` may read; :class:`Conflict`
    until the transfer is done."""
    row = _own(session, transfer_id, user)
    if row.result_take_id is None:
        raise Conflict(f"transfer {transfer_id} has no result yet (status {row.status})")
    take = get_take(session, row.result_take_id)
    return f"transfer-{row.id}.bvh", take.original_bvh
