"""Live style preview: restyle a short take for one target at once, without a job.

The segmentation of a take against the transfer database (eq. 8-11) depends only on the take
and the active model's fragments, so :func:`preview_transfer` computes it once
(:func:`app.style.transfer.segmenting.segment_input`) and keeps it in a small LRU cache in the
process (:class:`SegmentationCache`, keyed by take id and the model's id and version); each
new target redoes only the choice of blends (eq. 12, on the model's prediction grids of each
candidate set, also kept) and the synthesis
(:func:`app.style.transfer.synthesis.synthesize`), the same two calls the queued transfer
makes through ``restyle``. Nothing is stored: the queued transfer (``POST /transfers``)
remains the way to a saved, downloadable result, and the only way for takes longer than
:attr:`app.settings.Settings.preview_max_seconds` (``MOTIONSTYLE_PREVIEW_MAX_SECONDS``,
60 s by default), which the route passes in as ``max_seconds``.
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Any

from sqlalchemy.orm import Session

from app.errors import InvalidInput
from app.services.blends import json_ready
from app.services.motion_views import motion_view
from app.services.takes import get_readable_take, load_take_motion
from app.services.trained_models import active_model, load_model_artifact
from app.services.transfer_databases import model_database
from app.services.transfers import check_take_fits_model
from app.settings import DEFAULT_PREVIEW_MAX_SECONDS
from app.style.transfer.segmenting import Segmented, segment_input
from app.style.transfer.synthesis import synthesize
from app.tables import User

__all__ = [
    "PREVIEW_CACHE_SIZE",
    "SegmentationCache",
    "preview_cache",
    "preview_transfer",
]

#: Segmented takes kept per API process (each holds the database's fragments and the take).
PREVIEW_CACHE_SIZE = 8


@dataclass(frozen=True)
class _Entry:
    segmented: Segmented
    model: Any  # the fitted style model of the artefact
    grids: dict = field(default_factory=dict)  # eq. 12 grids per candidate set (synthesize)


class SegmentationCache:
    """A bounded, thread-safe LRU of segmented takes keyed by ``(take, model, version)``.

    Storing an entry for another model drops every entry of the earlier model(s): a model
    change (activation, retraining) invalidates the cache.
    """

    def __init__(self, maxsize: int = PREVIEW_CACHE_SIZE) -> None:
        if maxsize < 1:
            raise ValueError(f"maxsize must be >= 1, got {maxsize}")
        self.maxsize = maxsize
        self._items: OrderedDict[tuple, _Entry] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, key: tuple) -> _Entry | None:
        with self._lock:
            entry = self._items.get(key)
            if entry is not None:
                self._items.move_to_end(key)
            return entry

    def put(self, key: tuple, entry: _Entry) -> None:
        with self._lock:
            for old in [k for k in self._items if k[1:] != key[1:]]:
                del self._items[old]
            self._items[key] = entry
            self._items.move_to_end(key)
            while len(self._items) > self.maxsize:
                self._items.popitem(last=False)

    def keys(self) -> list[tuple]:
        with self._lock:
            return list(self._items)

    def clear(self) -> None:
        with self._lock:
            self._items.clear()

    def __len__(self) -> int:
        return len(self._items)


_CACHE = SegmentationCache()


def preview_cache() -> SegmentationCache:
    """The process's cache (tests and benches clear it)."""
    return _CACHE


def preview_transfer(
    session: Session,
    *,
    take_id: int,
    target: dict[str, float],
    clip_to_reach: bool = False,
    user: User,
    max_seconds: float = DEFAULT_PREVIEW_MAX_SECONDS,
    cache: SegmentationCache | None = None,
) -> dict[str, Any]:
    """The take restyled to ``target`` by the active model, as viewer JSON with its report.

    Returns ``{"take_id", "model_id", "target", "clip_to_reach", "segmentation_cached",
    "seconds", "motion", "report"}``: ``motion`` is the ``MotionView`` of
    ``GET /takes/{id}/motion``, ``report`` the transfer report (per-snippet summary).
    Raises :class:`NotFound` for a take ``user`` may not read, :class:`Conflict` like
    ``create_transfer`` (no active model, another skeleton or frame rate) and
    :class:`InvalidInput` for a take longer than ``max_seconds``.
    """
    t0 = time.perf_counter()
    cache = _CACHE if cache is None else cache
    take = get_readable_take(session, take_id, user)
    duration = take.n_frames / take.fps
    if duration > max_seconds:
        raise InvalidInput(
            f"take {take.id} lasts {duration:.1f} s; the live preview takes at most "
            f"{max_seconds:g} s: start a queued transfer (POST /transfers) instead"
        )
    model = active_model(session)
    key = (take.id, model.id, int(model.version or 1))
    entry = cache.get(key)
    cached = entry is not None
    if entry is None:
        check_take_fits_model(session, take, model)
        artifact = load_model_artifact(model)
        database = model_database(session, model, artifact)
        Y = load_take_motion(session, take.id)
        goal = (target["flow"], target["weight"], target["time"])
        entry = _Entry(segment_input(Y, database, target=goal), artifact.model)
        cache.put(key, entry)
    result = synthesize(
        entry.segmented,
        entry.model,
        (target["flow"], target["weight"], target["time"]),
        clip_to_reach=bool(clip_to_reach),
        grid_cache=entry.grids,
    )
    report = json_ready(result.report.to_dict())
    report["model_id"] = model.id
    return {
        "take_id": take.id,
        "model_id": model.id,
        "target": dict(target),
        "clip_to_reach": bool(clip_to_reach),
        "segmentation_cached": cached,
        "seconds": time.perf_counter() - t0,
        "motion": motion_view(result.motion),
        "report": report,
    }
