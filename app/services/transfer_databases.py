"""The transfer database of a trained model, built once per process and kept.

A transfer restyles its input with the model's labelled seed fragments (sec. 7): their
motions, the Effort and content coefficients the model was trained with, their action names,
medoid flags and stored matching SSDs (a
:class:`app.style.transfer.database.FragmentTable`), turned into a
:class:`app.style.transfer.database.TransferDatabase` by
:func:`app.style.transfer.database.database_from_table` (pose encoding, content features,
the learned content metric, the SSD matrix). For a 20 s input that is most of a transfer's
work (about 3 s of 3.4 s with 250 fragments), and it is the same for every transfer with the
same model. :func:`model_database` therefore keeps the database in a small LRU in the process
(the worker's, or the API's for the live preview and the in-process worker), keyed by

- the model row (id, version, creation time: ids come back after rows are deleted), and
- the model's fragments as stored now: which still exist, with their take, frames, action
  and medoid flag, and how many of their matching SSDs are stored.

Deleting a fragment, re-matching (new medoids or matches) or a new model gives a new key,
so the next transfer builds the database again; an entry of a key no longer asked for
drops out of the LRU. The kept database is read only by the pipeline (it memoises
alignments of fragment pairs in it, which are the same for every caller).
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from typing import Any

import numpy as np
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from app.errors import Conflict
from app.services.fragments import load_fragment_motions
from app.services.matching import content_name
from app.style.transfer.database import FragmentTable, TransferDatabase, database_from_table
from app.tables import ContentMatch, Fragment, TrainedModel

__all__ = [
    "DATABASE_CACHE_SIZE",
    "DatabaseCache",
    "database_cache",
    "model_database",
]

#: Transfer databases kept per process (the active model's, and one more for a transfer
#: still pinned to the model before it).
DATABASE_CACHE_SIZE = 2


class DatabaseCache:
    """A bounded, thread-safe LRU of transfer databases."""

    def __init__(self, maxsize: int = DATABASE_CACHE_SIZE) -> None:
        if maxsize < 1:
            raise ValueError(f"maxsize must be >= 1, got {maxsize}")
        self.maxsize = maxsize
        self._items: OrderedDict[tuple, TransferDatabase] = OrderedDict()
        self._lock = threading.Lock()
        self.hits = 0
        self.misses = 0

    def get(self, key: tuple) -> TransferDatabase | None:
        with self._lock:
            found = self._items.get(key)
            if found is None:
                self.misses += 1
                return None
            self.hits += 1
            self._items.move_to_end(key)
            return found

    def put(self, key: tuple, database: TransferDatabase) -> None:
        with self._lock:
            self._items[key] = database
            self._items.move_to_end(key)
            while len(self._items) > self.maxsize:
                self._items.popitem(last=False)

    def clear(self) -> None:
        with self._lock:
            self._items.clear()
            self.hits = self.misses = 0

    def __len__(self) -> int:
        return len(self._items)


_CACHE = DatabaseCache()


def database_cache() -> DatabaseCache:
    """The process's cache (tests and benches clear it)."""
    return _CACHE


def _stored_fragments(session: Session, ids: list[int]) -> dict[int, Any]:
    """The rows of those of ``ids`` that still exist: id, take, frames, action, medoid."""
    return {
        r.id: r for r in session.execute(
            select(Fragment.id, Fragment.take_id, Fragment.start, Fragment.end,
                   Fragment.action, Fragment.is_medoid).where(Fragment.id.in_(ids))
        )
    }


def _match_count(session: Session, ids: list[int]) -> int:
    return int(session.scalar(
        select(func.count()).select_from(ContentMatch).where(
            ContentMatch.fragment_i_id.in_(ids), ContentMatch.fragment_j_id.in_(ids)
        )
    ) or 0)


def _ssd_from_matches(session: Session, ids: list[int], have: int) -> np.ndarray | None:
    """The stored matching SSD matrix of ``ids`` (content-neighbour choice) when complete
    (``have`` of the pairs are stored)."""
    n = len(ids)
    if have != n * (n - 1) // 2:
        return None
    pos = {fid: k for k, fid in enumerate(ids)}
    S = np.zeros((n, n))
    for i, j, d in session.execute(
        select(ContentMatch.fragment_i_id, ContentMatch.fragment_j_id, ContentMatch.ssd).where(
            ContentMatch.fragment_i_id.in_(ids), ContentMatch.fragment_j_id.in_(ids)
        )
    ):
        S[pos[i], pos[j]] = S[pos[j], pos[i]] = d
    return S


def _table(session: Session, model: TrainedModel, artifact: Any, rows: dict[int, Any],
           n_matches: int, progress: Any) -> FragmentTable:
    """The transfer database's fragments: ``model``'s labelled seed fragments that still
    exist (``rows``), with the coefficients and Effort it was trained with (``artifact`` is
    its loaded artefact). :class:`Conflict` when fewer than two of them are left."""
    all_ids = [int(i) for i in artifact.fragment_ids]
    keep = [k for k, i in enumerate(all_ids) if i in rows]
    ids = [all_ids[k] for k in keep]
    if len(ids) < 2:
        raise Conflict(f"model {model.id}'s fragments were deleted; train a new model")
    if progress is not None:
        progress(0.05, f"loading {len(ids)} database fragments")
    return FragmentTable(
        load_fragment_motions(session, ids),
        artifact.fragment_efforts[keep],
        artifact.fragment_coefficients[keep],
        ids,
        actions=[content_name(rows[i].action) for i in ids],
        neighbour_ssd=_ssd_from_matches(session, ids, n_matches),
        medoids=[k for k, i in enumerate(ids) if rows[i].is_medoid],
    )


def model_database(
    session: Session, model: TrainedModel, artifact: Any, progress: Any = None,
    *, cache: DatabaseCache | None = None,
) -> TransferDatabase:
    """The transfer database of ``model`` (``artifact`` is its loaded artefact): its seed
    fragments that still exist, through ``database_from_table``; from the process's cache
    when the model and those fragments are unchanged (see the module docstring).
    :class:`Conflict` when fewer than two of them are left. ``progress(fraction, message)``
    is told when the fragments are loaded (a cache miss)."""
    cache = _CACHE if cache is None else cache
    ids = [int(i) for i in artifact.fragment_ids]
    rows = _stored_fragments(session, ids)
    n_matches = _match_count(session, list(rows))
    key = (
        model.id, int(model.version or 1), model.created_at,
        tuple(tuple(rows[i]) for i in sorted(rows)), n_matches,
    )
    found = cache.get(key)
    if found is not None:
        return found
    database = database_from_table(_table(session, model, artifact, rows, n_matches, progress))
    cache.put(key, database)
    return database
