"""Machine Effort estimates stored as labels with ``source = "estimate"`` (no annotator).

They come from :mod:`app.style.effort` (kinematic descriptors mapped to [-3, 3]); the
mapping is fitted on expert labels when at least ``MIN_EXPERT_ITEMS`` items have some, else
the fixed default is used. An item has at most one estimate row: storing again updates it.

Every fragment and blend gets its estimate from the use case that creates it (fragment
creation, dataset import, demo seeding, blend generation). The ``estimates.recompute`` task
fills in the estimate of every item that lacks one (migration 0004 queues it after deleting
the estimates of the earlier, position-dependent descriptors). Admins always read estimates
(``estimate`` of fragments and blends); other users only when the project shows them.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, TypeVar

import numpy as np
from pydantic import BaseModel
from sqlalchemy import select
from sqlalchemy.orm import Session

from app import access
from app.motion.errors import MotionError
from app.motion.skeleton import Motion
from app.schemas.common import EffortValues
from app.schemas.tasks import RecomputeEstimatesPayload
from app.services.job_types import TaskContext
from app.services.labels import upsert_estimate
from app.services.motion_views import load_item_motion
from app.style.effort import EffortEstimator, motion_descriptors
from app.tables import Blend, Fragment, Label, item_key
from app.tables.users import User

__all__ = [
    "MIN_EXPERT_ITEMS",
    "RECOMPUTE_BATCH",
    "RECOMPUTE_TASK",
    "estimate_items",
    "estimate_motions",
    "estimates_of",
    "estimates_shown_to",
    "fitted_estimator",
    "items_without_estimate",
    "recompute_estimates",
    "store_estimate_values",
    "store_estimates",
    "store_motion_estimates",
    "with_estimates",
]

MIN_EXPERT_ITEMS = 10
RECOMPUTE_TASK = "estimates.recompute"
#: Items computed before each write (and commit) of the recompute task.
RECOMPUTE_BATCH = 200

ReadSchema = TypeVar("ReadSchema", bound=BaseModel)


def _estimator(session: Session) -> EffortEstimator:
    """Fitted on the mean expert label of items with one, when there are enough."""
    rows = session.execute(
        select(Label.item_key, Label.flow, Label.weight, Label.time).where(
            Label.source == "expert", Label.is_repeat.is_(False)
        )
    ).all()
    by_item: dict[str, list[tuple[float, float, float]]] = {}
    for key, f, w, t in rows:
        by_item.setdefault(key, []).append((f, w, t))
    if len(by_item) < MIN_EXPERT_ITEMS:
        return EffortEstimator()
    keys = sorted(by_item)
    D = _descriptors([_motion_of(session, k) for k in keys], partial=True)
    ok = np.isfinite(D).all(1)
    if ok.sum() < MIN_EXPERT_ITEMS:
        return EffortEstimator()
    E = np.array([np.mean(by_item[k], axis=0) for k in keys])
    return EffortEstimator().fit(D[ok], E[ok])


def fitted_estimator(session: Session) -> EffortEstimator:
    """The estimator the stored estimates come from now (fitted on the expert labels when
    there are enough), for a use case that estimates many batches of new items with one."""
    return _estimator(session)


def _descriptors(motions: Sequence[Motion], *, partial: bool) -> np.ndarray:
    """Descriptors (n, 3); with ``partial`` a NaN row for a motion that has none."""
    rows = []
    for m in motions:
        try:
            rows.append(motion_descriptors(m))
        except MotionError:
            if not partial:
                raise
            rows.append(np.full(3, np.nan))
    return np.array(rows).reshape(len(rows), 3)


def _motion_of(session: Session, key: str):
    kind, _, number = key.partition(":")
    return load_item_motion(session, "fragment" if kind == "f" else "blend", int(number))


def estimate_motions(
    session: Session,
    motions: Sequence[Motion],
    estimator: EffortEstimator | None = None,
    *,
    partial: bool = False,
) -> np.ndarray:
    """Effort estimates (n, 3) of motions (the estimator reads the expert labels).

    A motion without descriptors (fewer than 4 frames, a skeleton of zero size) raises
    :class:`app.motion.errors.MotionError`; with ``partial`` it gets a NaN row instead, for
    which :func:`store_estimate_values` stores nothing.
    """
    if not motions:
        return np.zeros((0, 3))
    D = _descriptors(motions, partial=partial)
    ok = np.isfinite(D).all(1)
    out = np.full((len(motions), 3), np.nan)
    if ok.any():
        est = estimator if estimator is not None else _estimator(session)
        out[ok] = est.predict(D[ok])
    return out


def estimate_items(
    session: Session,
    items: Sequence[tuple[str, int]],
    estimator: EffortEstimator | None = None,
    *,
    partial: bool = False,
) -> np.ndarray:
    """Effort estimates (n, 3) of stored ``items`` = ``[(item_type, item_id), ...]``."""
    motions = [load_item_motion(session, t, i) for t, i in items]
    return estimate_motions(session, motions, estimator, partial=partial)


def store_estimate_values(
    session: Session, items: Sequence[tuple[str, int]], values: np.ndarray
) -> list[Label]:
    """Insert or update the estimate label of each item to ``values`` (n, 3), skipping NaN
    rows (items without descriptors); flushes."""
    return [
        upsert_estimate(session, item_type, item_id, {"flow": f, "weight": w, "time": t})
        for (item_type, item_id), (f, w, t) in zip(items, np.asarray(values).tolist(), strict=True)
        if np.isfinite([f, w, t]).all()
    ]


def store_estimates(session: Session, items: Sequence[tuple[str, int]]) -> list[Label]:
    """Estimate stored items and store the estimates (flushes, does not commit)."""
    return store_estimate_values(session, items, estimate_items(session, items))


def store_motion_estimates(
    session: Session, items: Sequence[tuple[str, int]], motions: Sequence[Motion]
) -> list[Label]:
    """Store the estimates of new items whose motions the caller holds (flushes only); an
    item whose motion has no descriptors (see :func:`estimate_motions`) gets none."""
    return store_estimate_values(session, items, estimate_motions(session, motions, partial=True))


# --- backfill -----------------------------------------------------------------------------


def items_without_estimate(session: Session) -> list[tuple[str, int]]:
    """Every fragment, then every blend, that has no estimate yet (by id)."""
    has = select(Label.item_key).where(Label.source == "estimate")
    out: list[tuple[str, int]] = []
    for item_type, model, prefix in (("fragment", Fragment, "f:"), ("blend", Blend, "b:")):
        ids = session.scalars(select(model.id).order_by(model.id)).all()
        done = {k for k in session.scalars(has.where(Label.item_key.like(f"{prefix}%")))}
        out += [(item_type, int(i)) for i in ids if item_key(item_type, i) not in done]
    return out


def recompute_estimates(ctx: TaskContext, payload: RecomputeEstimatesPayload) -> dict[str, Any]:
    """Task ``estimates.recompute``: store an estimate for every item that has none.

    Works in batches of :data:`RECOMPUTE_BATCH` items: each is computed before it is
    written and committed, so SQLite's write lock is held only for the inserts. Idempotent
    (an item that got its estimate meanwhile is skipped; a re-run finds what is left).
    """
    session = ctx.session
    todo = items_without_estimate(session)
    estimator = _estimator(session) if todo else EffortEstimator()
    stored = 0
    for start in range(0, len(todo), RECOMPUTE_BATCH):
        ctx.check_cancelled()
        batch = todo[start : start + RECOMPUTE_BATCH]
        values = estimate_items(session, batch, estimator, partial=True)
        stored += len(store_estimate_values(session, batch, values))
        session.commit()
        done = start + len(batch)
        ctx.progress(done / len(todo), f"{done} of {len(todo)} items")
    return {
        "estimated": stored,
        "without_descriptors": len(todo) - stored,
        "mapping": "fitted" if estimator.coef is not None else "default",
    }


# --- reading ------------------------------------------------------------------------------


def estimates_of(
    session: Session, item_type: str, ids: Sequence[int]
) -> dict[int, dict[str, float]]:
    """The stored estimate of each item of ``ids`` that has one, by id."""
    if not ids:
        return {}
    keys = {item_key(item_type, i): int(i) for i in ids}
    rows = session.execute(
        select(Label.item_key, Label.flow, Label.weight, Label.time).where(
            Label.source == "estimate", Label.item_key.in_(list(keys))
        )
    ).all()
    return {keys[k]: {"flow": f, "weight": w, "time": t} for k, f, w, t in rows}


def estimates_shown_to(session: Session, user: User) -> bool:
    """Admins always see machine estimates; others when the project shows them
    (:func:`app.access.estimates_shown_to`)."""
    return access.estimates_shown_to(session, user)


def with_estimates(
    session: Session, user: User, item_type: str, rows: Sequence[Any], schema: type[ReadSchema]
) -> list[ReadSchema]:
    """``rows`` (fragments or blends) as ``schema`` with their ``estimate`` filled in when
    ``user`` may see it (None otherwise, and for an item without one)."""
    found = estimates_of(session, item_type, [r.id for r in rows])
    shown = bool(found) and estimates_shown_to(session, user)
    out = []
    for r in rows:
        item = schema.model_validate(r)
        value = found.get(r.id) if shown else None
        item.estimate = None if value is None else EffortValues(**value)  # type: ignore[attr-defined]
        out.append(item)
    return out
