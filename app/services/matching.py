"""Content matching (sec. 4): all-pairs DTW SSD of the fragments, then content clusters.

Fragments are compared only with fragments on the same skeleton (their pose arrays have the
same width); each skeleton's fragments are grouped separately and cluster numbers are made
unique across skeletons. A fragment's action name is its content: fragments with a name
are grouped by it (:func:`app.motion.clustering.content_groups`), and only fragments
without one (an imported dataset without ``fragments.csv``, see `UNNAMED_ACTION`) are
clustered by SSD, so a match, and hence a blend, never pairs two named actions.

Results: one ``content_matches`` row per unordered pair, and ``fragments.cluster`` /
``fragments.is_medoid``.

Large fragment sets are split into row blocks of the SSD matrix run as child jobs
(``matching.ssd_rows``), each writing its pairs; the parent then reads the matrix back and
clusters. A re-run rewrites the same rows.

Above ``Settings.matching_graph_above`` fragments on one skeleton, the N x N matrix gives way
to the neighbour graph: each fragment's exact `NEIGHBOURS_K` nearest fragments
(:func:`app.motion.dtw_neighbours.ssd_neighbours`, rows in blocks of `GRAPH_CHUNK_ROWS` run
as the same child jobs, which return their neighbours to the parent); the parent stores the
symmetrised graph's edges as ``content_matches`` rows (O(N K)), groups the fragments by
:func:`app.motion.graph_clustering.graph_content_groups` and marks as matched the edges
inside a group, so blend pairs are graph neighbours of the same content.
"""

from __future__ import annotations

import logging
from collections import Counter, defaultdict
from collections.abc import Sequence
from typing import Any

import numpy as np
from sqlalchemy import delete, func, insert, select, update
from sqlalchemy.orm import Session

from app.errors import Conflict
from app.motion import clustering, dtw, dtw_neighbours, graph_clustering, pose
from app.motion.skeleton import Motion
from app.schemas.tasks import MatchingPayload, SsdRowsPayload
from app.services.job_types import WAIT_FOR_CHILDREN, TaskContext
from app.services.jobs import enqueue_job, scoped_key
from app.services.takes import load_take_motion
from app.tables import ContentMatch, Fragment, Job, Take

__all__ = [
    "CHUNK_ROWS",
    "GRAPH_CHUNK_ROWS",
    "NEIGHBOURS_K",
    "SPLIT_ABOVE_FRAGMENTS",
    "UNNAMED_ACTION",
    "MATCHING_TASK",
    "ROWS_TASK",
    "enqueue_matching",
    "content_name",
    "fragment_content",
    "graph_blocks",
    "list_clusters",
    "run_matching",
    "run_ssd_rows",
]

logger = logging.getLogger(__name__)

MATCHING_TASK = "matching.run"
ROWS_TASK = "matching.ssd_rows"
#: Above this many fragments on one skeleton, the matrix is computed by child jobs.
SPLIT_ABOVE_FRAGMENTS = 150
#: Average rows of the SSD matrix per child job (blocks are balanced by pair count).
CHUNK_ROWS = 48
INSERT_BATCH = 5000
#: Nearest neighbours kept per fragment when matching works from the neighbour graph.
NEIGHBOURS_K = 10
#: Rows of the neighbour graph per child job (every row costs about the same).
GRAPH_CHUNK_ROWS = 1000
#: The action stored for a fragment that came without one (dataset import without
#: ``fragments.csv``): not a content name, so such fragments are clustered by SSD.
UNNAMED_ACTION = "imported"


def content_name(action: str | None) -> str | None:
    """A fragment's content name, or None when its action names no content."""
    if action is None or action == UNNAMED_ACTION or not clustering.is_named(action):
        return None
    return action.strip()


def _fragment_poses(session: Session, fragments: Sequence[Fragment]) -> list[np.ndarray]:
    """Pose arrays (F_k, 3J + 4); each take's motion is decoded once."""
    takes: dict[int, Motion] = {}
    out = []
    for frag in fragments:
        if frag.take_id not in takes:
            takes[frag.take_id] = load_take_motion(session, frag.take_id)
        out.append(pose.encode(takes[frag.take_id].slice(frag.start, frag.end)))
    return out


def fragment_content(session: Session, fragments: Sequence[Fragment]) -> list[np.ndarray]:
    """Content features (F_k, 3J) of each fragment: joint exponential maps of the pose array.

    These keep each fragment's mean posture and amplitude (style information the style
    models need), and do not depend on which other fragments are asked for.
    """
    return [pose.content_features(P) for P in _fragment_poses(session, fragments)]


def matching_content(session: Session, fragments: Sequence[Fragment]) -> list[np.ndarray]:
    """Features for content matching only: :func:`app.motion.clustering.matching_features`.

    Shared joint charts (so limbs near 180 degrees stay on one exponential-map branch) and
    each fragment's mean and amplitude removed. The charts depend on the whole set, so every
    SSD block of one matching run computes them over the same full list of fragments.
    """
    return clustering.matching_features(_fragment_poses(session, fragments))


def _groups(session: Session, fragment_ids: Sequence[int] | None = None) -> dict[int, list[int]]:
    """Fragment ids by skeleton id, each list sorted."""
    stmt = select(Fragment.id, Take.skeleton_id).join(Take, Take.id == Fragment.take_id)
    if fragment_ids is not None:
        stmt = stmt.where(Fragment.id.in_(list(fragment_ids)))
    groups: dict[int, list[int]] = defaultdict(list)
    for fid, sid in session.execute(stmt.order_by(Fragment.id)):
        groups[int(sid)].append(int(fid))
    return dict(groups)


def enqueue_matching(
    session: Session,
    *,
    n_clusters: int | None = None,
    created_by_id: int | None = None,
    idempotency_key: str | None = None,
) -> Job:
    """Queue a matching run over every fragment and commit; 409 without two fragments."""
    n = session.scalar(select(func.count()).select_from(Fragment)) or 0
    if n < 2:
        raise Conflict(f"content matching needs at least 2 fragments, the database has {n}")
    job = enqueue_job(
        session,
        MATCHING_TASK,
        MatchingPayload.build(n_clusters=n_clusters),
        priority=5,
        idempotency_key=scoped_key(MATCHING_TASK, created_by_id, idempotency_key),
        created_by_id=created_by_id,
    )
    session.commit()
    return job


def row_blocks(n: int, n_blocks: int) -> list[tuple[int, int]]:
    """Split the rows of an upper-triangular n x n matrix into blocks of equal pair counts.

    Row ``r`` holds the ``n - 1 - r`` pairs ``(r, c > r)``, so equal row counts would give
    the first block most of the work; these boundaries give each block about
    ``n (n - 1) / 2 / n_blocks`` pairs, so the SSD children take about equally long.

    >>> row_blocks(10, 3)
    [(0, 2), (2, 4), (4, 10)]
    """
    total = n * (n - 1) // 2
    n_blocks = max(1, min(n_blocks, n))
    blocks, start, done = [], 0, 0
    for r in range(n):
        done += n - 1 - r
        if len(blocks) < n_blocks - 1 and done >= total * (len(blocks) + 1) / n_blocks:
            blocks.append((start, r + 1))
            start = r + 1
    blocks.append((start, n))
    return [b for b in blocks if b[1] > b[0]]


def _fragments_by_id(session: Session, ids: Sequence[int]) -> list[Fragment]:
    rows = {f.id: f for f in session.scalars(select(Fragment).where(Fragment.id.in_(list(ids))))}
    return [rows[i] for i in ids if i in rows]


def _write_pairs(session: Session, ids: Sequence[int], rows: range, D: np.ndarray) -> int:
    """Replace the content-match rows of pairs (ids[r], ids[c]) with r in ``rows``, c > r.

    ``D`` holds the distances of those rows: shape (len(rows), len(ids)).
    """
    row_ids = [ids[r] for r in rows]
    if not row_ids:
        return 0
    session.execute(
        delete(ContentMatch).where(
            ContentMatch.fragment_i_id.in_(row_ids), ContentMatch.fragment_j_id.in_(list(ids))
        )
    )
    batch: list[dict[str, Any]] = []
    written = 0
    for k, r in enumerate(rows):
        for c in range(r + 1, len(ids)):
            a, b = ids[r], ids[c]
            i, j = (a, b) if a < b else (b, a)
            batch.append({"fragment_i_id": i, "fragment_j_id": j, "ssd": float(D[k, c]),
                          "matched": False})
            if len(batch) >= INSERT_BATCH:
                session.execute(insert(ContentMatch), batch)
                written += len(batch)
                batch = []
    if batch:
        session.execute(insert(ContentMatch), batch)
        written += len(batch)
    return written


def _read_matrix(session: Session, ids: Sequence[int]) -> np.ndarray:
    pos = {fid: k for k, fid in enumerate(ids)}
    D = np.full((len(ids), len(ids)), np.nan)
    np.fill_diagonal(D, 0.0)
    stmt = select(ContentMatch.fragment_i_id, ContentMatch.fragment_j_id, ContentMatch.ssd).where(
        ContentMatch.fragment_i_id.in_(list(ids)), ContentMatch.fragment_j_id.in_(list(ids))
    )
    for i, j, d in session.execute(stmt):
        D[pos[i], pos[j]] = D[pos[j], pos[i]] = d
    missing = np.argwhere(np.isnan(D))
    if missing.size:
        a, b = missing[0]
        raise Conflict(
            f"content distance of fragments {ids[a]} and {ids[b]} is missing; "
            "a fragment was added while matching ran, run matching again"
        )
    return D


def run_ssd_rows(ctx: TaskContext, payload: SsdRowsPayload) -> dict:
    """Child task: SSD rows ``payload.rows = (r0, r1)`` of the fragments ``payload.ids``."""
    ids = list(payload.ids)
    r0, r1 = payload.rows
    frags = _fragments_by_id(ctx.session, ids)
    if len(frags) != len(ids):
        raise Conflict("a fragment was deleted while matching ran; run matching again")
    seqs = matching_content(ctx.session, frags)
    if _uses_graph(ctx, len(ids)):
        idx, dist = _neighbours(ctx, seqs, range(r0, r1))
        out: dict[str, Any] = {"rows": [r0, r1], "skeleton_id": payload.skeleton_id,
                               "neighbours": idx.tolist(), "ssd": dist.tolist()}
        if r0 == 0:
            out["ids"] = ids
        return out
    D = np.zeros((r1 - r0, len(ids)))
    for k, r in enumerate(range(r0, r1)):
        ctx.check_cancelled()
        for c in range(r + 1, len(ids)):
            D[k, c] = dtw.ssd(seqs[r], seqs[c])
        ctx.progress((k + 1) / max(r1 - r0, 1), f"row {r + 1} of {len(ids)}")
    written = _write_pairs(ctx.session, ids, range(r0, r1), D)
    out = {"rows": [r0, r1], "pairs": written}
    if r0 == 0:  # the first block tells the parent which fragments the matrix covers
        out.update(ids=ids, skeleton_id=payload.skeleton_id)
    return out


def _cluster_group(
    session: Session, ids: list[int], D: np.ndarray, n_clusters: int | None, offset: int
) -> int:
    """Group one skeleton's fragments (by action name, SSD clusters for the unnamed ones);
    write clusters, medoids and matched flags."""
    action = {
        int(fid): a
        for fid, a in session.execute(select(Fragment.id, Fragment.action).where(
            Fragment.id.in_(ids)))
    }
    names = [content_name(action[fid]) for fid in ids]
    unnamed = [r for r, n in enumerate(names) if n is None]
    labels = clustering.content_groups(
        names, D[np.ix_(unnamed, unnamed)] if len(unnamed) > 1 else None, n_clusters=n_clusters
    )
    medoid_rows = {int(m) for m in clustering.medoids(D, labels)}
    uniq = sorted(set(labels.tolist()))
    renum = {old: offset + n for n, old in enumerate(uniq)}
    for r, fid in enumerate(ids):
        session.execute(
            update(Fragment)
            .where(Fragment.id == fid)
            .values(cluster=renum[int(labels[r])], is_medoid=r in medoid_rows)
        )
    by_cluster: dict[int, list[int]] = defaultdict(list)
    for r, fid in enumerate(ids):
        by_cluster[int(labels[r])].append(fid)
    session.execute(
        update(ContentMatch)
        .where(ContentMatch.fragment_i_id.in_(ids), ContentMatch.fragment_j_id.in_(ids))
        .values(matched=False)
    )
    for members in by_cluster.values():
        if len(members) > 1:
            session.execute(
                update(ContentMatch)
                .where(
                    ContentMatch.fragment_i_id.in_(members),
                    ContentMatch.fragment_j_id.in_(members),
                )
                .values(matched=True)
            )
    return len(uniq)


def _uses_graph(ctx: TaskContext, n: int) -> bool:
    """Whether a skeleton's ``n`` fragments are matched by their neighbour graph."""
    return n > ctx.settings.matching_graph_above


def _neighbours(ctx: TaskContext, seqs: list[np.ndarray], rows: range):
    """The exact nearest neighbours (positions in ``seqs``) and SSDs of ``rows``."""

    def _progress(done: int, total: int) -> None:
        ctx.check_cancelled()
        ctx.progress(0.9 * done / max(total, 1), f"{done} of {total} rows")

    k = min(NEIGHBOURS_K, len(seqs) - 1)
    return dtw_neighbours.ssd_neighbours(seqs, k, rows=list(rows), progress=_progress)


def graph_blocks(n: int) -> list[tuple[int, int]]:
    """Rows of an n-fragment neighbour graph in child-job blocks of `GRAPH_CHUNK_ROWS`."""
    return [(a, min(a + GRAPH_CHUNK_ROWS, n)) for a in range(0, n, GRAPH_CHUNK_ROWS)]


def _graph_from_results(parts: list[dict]) -> dict[int, tuple[list[int], np.ndarray, np.ndarray]]:
    """Each graph-matched skeleton's ids and (N, K) neighbours and SSDs from its children."""
    ids = {int(p["skeleton_id"]): [int(i) for i in p["ids"]] for p in parts
           if "neighbours" in p and "ids" in p}
    out = {}
    for sid, group in ids.items():
        mine = sorted((p for p in parts if "neighbours" in p and int(p["skeleton_id"]) == sid),
                      key=lambda p: p["rows"][0])
        idx = np.array([row for p in mine for row in p["neighbours"]], dtype=np.int64)
        dist = np.array([row for p in mine for row in p["ssd"]], dtype=np.float64)
        if idx.shape[0] != len(group):
            raise Conflict("a block of the neighbour graph is missing; run matching again")
        out[sid] = (group, idx, dist)
    return out


def _store_graph(session: Session, ids: list[int], idx: np.ndarray, dist: np.ndarray,
                 n_clusters: int | None, offset: int) -> int:
    """Write one skeleton's neighbour graph as content matches, its groups and medoids."""
    action = dict(session.execute(select(Fragment.id, Fragment.action).where(
        Fragment.id.in_(ids))).all()) if len(ids) <= INSERT_BATCH else {
        int(f): a for f, a in session.execute(select(Fragment.id, Fragment.action))}
    labels = graph_clustering.graph_content_groups(
        [content_name(action[f]) for f in ids], idx, dist, n_clusters=n_clusters)
    medoid_rows = {int(m) for m in graph_clustering.graph_medoids(idx, dist, labels)}
    uniq = sorted(set(labels.tolist()))
    renum = {old: offset + n for n, old in enumerate(uniq)}
    for a in range(0, len(ids), INSERT_BATCH):  # every pair of a skeleton starts in it
        session.execute(delete(ContentMatch).where(
            ContentMatch.fragment_i_id.in_(ids[a : a + INSERT_BATCH])))
    ea, eb, ew = graph_clustering.graph_edges(idx, dist)
    rows = [{"fragment_i_id": ids[x], "fragment_j_id": ids[y], "ssd": float(w),
             "matched": bool(labels[x] == labels[y])}
            for x, y, w in zip(ea.tolist(), eb.tolist(), ew.tolist(), strict=True)]
    for a in range(0, len(rows), INSERT_BATCH):
        session.execute(insert(ContentMatch), rows[a : a + INSERT_BATCH])
    session.execute(update(Fragment), [
        {"id": fid, "cluster": renum[int(labels[r])], "is_medoid": r in medoid_rows}
        for r, fid in enumerate(ids)])
    return len(uniq)


def _spawn_blocks(ctx: TaskContext, groups: dict[int, list[int]]) -> None:
    chunks = [
        SsdRowsPayload.build(ids=ids, rows=(r0, r1), skeleton_id=sid)
        for sid, ids in groups.items()
        for r0, r1 in (graph_blocks(len(ids)) if _uses_graph(ctx, len(ids))
                       else row_blocks(len(ids), -(-len(ids) // CHUNK_ROWS)))
    ]
    # progress before the first write: on SQLite a later side write would wait
    ctx.progress(0.05, f"queueing {len(chunks)} SSD blocks")
    ctx.spawn_children(ROWS_TASK, chunks)


def _compute_in_process(ctx: TaskContext, groups: dict[int, list[int]]):
    """Every skeleton's matrix (or neighbour graph) before the first write (SQLite: short
    write lock); then the matrices' pairs are written."""
    session = ctx.session
    matrices, graphs = {}, {}
    for sid, ids in groups.items():
        seqs = matching_content(session, _fragments_by_id(session, ids))
        ctx.check_cancelled()
        if _uses_graph(ctx, len(ids)):
            idx, dist = _neighbours(ctx, seqs, range(len(ids)))
            graphs[sid] = (ids, idx, dist)
            continue

        def _progress(done: int, total: int) -> None:
            ctx.progress(0.9 * done / max(total, 1), f"{done} of {total} pairs")

        matrices[sid] = (
            dtw.ssd_matrix(seqs, progress=_progress) if len(ids) > 1 else np.zeros((1, 1))
        )
    for sid, D in matrices.items():
        _write_pairs(session, groups[sid], range(len(groups[sid])), D)
        logger.info("skeleton %s: %d fragments matched", sid, len(groups[sid]))
    return matrices, graphs


def run_matching(ctx: TaskContext, payload: MatchingPayload) -> dict:
    """Task ``matching.run``: all-pairs SSD (or the neighbour graph) + clustering."""
    session = ctx.session
    n_clusters = payload.n_clusters
    if ctx.resumed:  # the children wrote the matrices of the fragments they were given
        parts = ctx.children_results()
        graphs = _graph_from_results(parts)
        groups = {
            int(part["skeleton_id"]): [int(i) for i in part["ids"]]
            for part in parts
            if "ids" in part
        }
        matrices = {sid: _read_matrix(session, ids) for sid, ids in groups.items()
                    if sid not in graphs}
    else:
        groups = _groups(session)
        if sum(len(v) for v in groups.values()) < 2:
            raise Conflict("content matching needs at least 2 fragments")
        if any(len(ids) > SPLIT_ABOVE_FRAGMENTS for ids in groups.values()):
            _spawn_blocks(ctx, groups)
            return WAIT_FOR_CHILDREN
        matrices, graphs = _compute_in_process(ctx, groups)
    offset = 0
    for sid, ids in sorted(groups.items()):
        ctx.check_cancelled()
        if sid in graphs:
            _, idx, dist = graphs[sid]
            offset += _store_graph(session, ids, idx, dist, n_clusters, offset)
        else:
            offset += _cluster_group(session, ids, matrices[sid], n_clusters, offset)
    session.flush()
    sizes = {
        str(cluster): int(n)
        for cluster, n in session.execute(
            select(Fragment.cluster, func.count()).group_by(Fragment.cluster)
        )
    }
    return {
        "n_fragments": sum(len(v) for v in groups.values()),
        "n_clusters": offset,
        "cluster_sizes": sizes,
        "neighbour_graph": sorted(graphs),
    }


def list_clusters(session: Session, *, limit: int = 50, offset: int = 0) -> dict[str, Any]:
    """Clusters with their fragments, medoid and action counts (``{"items", "total"}``)."""
    rows = session.execute(
        select(Fragment.id, Fragment.cluster, Fragment.action, Fragment.is_medoid)
        .where(Fragment.cluster.is_not(None))
        .order_by(Fragment.cluster, Fragment.id)
    ).all()
    clusters: dict[int, dict[str, Any]] = {}
    for fid, cluster, action, is_medoid in rows:
        c = clusters.setdefault(
            int(cluster), {"cluster": int(cluster), "fragment_ids": [], "medoid_id": None,
                           "actions": Counter()}
        )
        c["fragment_ids"].append(int(fid))
        c["actions"][action] += 1
        if is_medoid and c["medoid_id"] is None:
            c["medoid_id"] = int(fid)
    items = [dict(c, actions=dict(c["actions"])) for c in clusters.values()]
    return {"items": items[offset : offset + limit], "total": len(items)}
