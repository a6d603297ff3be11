"""Machine Effort estimates stored as labels with ``source = "estimate"`` (no annotator).

They come from :mod:`app.style.effort` (kinematic descriptors mapped to [-3, 3]); the
mapping is fitted on expert labels when at least ``MIN_EXPERT_ITEMS`` items have some, else
the fixed default is used. An item has at most one estimate row: storing again updates it.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from sqlalchemy import select
from sqlalchemy.orm import Session

from app.models import Label
from app.motion.skeleton import Motion
from app.services.labels import upsert_estimate
from app.services.motion_views import load_item_motion
from app.style.effort import EffortEstimator, motion_descriptors

__all__ = [
    "MIN_EXPERT_ITEMS",
    "estimate_items",
    "estimate_motions",
    "store_estimate_values",
    "store_estimates",
]

MIN_EXPERT_ITEMS = 10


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
    D = np.array([motion_descriptors(_motion_of(session, k)) for k in keys])
    E = np.array([np.mean(by_item[k], axis=0) for k in keys])
    return EffortEstimator().fit(D, E)


def _motion_of(session: Session, key: str):
    kind, _, number = key.partition(":")
    return load_item_motion(session, "fragment" if kind == "f" else "blend", int(number))


def estimate_motions(
    session: Session, motions: Sequence[Motion], estimator: EffortEstimator | None = None
) -> np.ndarray:
    """Effort estimates (n, 3) of motions (the estimator reads the expert labels)."""
    if not motions:
        return np.zeros((0, 3))
    est = estimator if estimator is not None else _estimator(session)
    return est.predict(np.array([motion_descriptors(m) for m in motions]))


def estimate_items(
    session: Session, items: Sequence[tuple[str, int]], estimator: EffortEstimator | None = None
) -> np.ndarray:
    """Effort estimates (n, 3) of stored ``items`` = ``[(item_type, item_id), ...]``."""
    motions = [load_item_motion(session, t, i) for t, i in items]
    return estimate_motions(session, motions, estimator)


def store_estimate_values(
    session: Session, items: Sequence[tuple[str, int]], values: np.ndarray
) -> list[Label]:
    """Insert or update the estimate label of each item to ``values`` (n, 3); flushes."""
    return [
        upsert_estimate(session, item_type, item_id, {"flow": f, "weight": w, "time": t})
        for (item_type, item_id), (f, w, t) in zip(items, np.asarray(values).tolist(), strict=True)
    ]


def store_estimates(session: Session, items: Sequence[tuple[str, int]]) -> list[Label]:
    """Estimate stored items and store the estimates (flushes, does not commit)."""
    return store_estimate_values(session, items, estimate_items(session, items))
