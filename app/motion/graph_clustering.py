"""Content groups from a K-nearest-neighbour graph instead of an SSD matrix (paper sec. 4 at
library scale).

The input is each fragment's K nearest fragments and their SSDs, as
:func:`app.motion.dtw_neighbours.ssd_neighbours` gives them (O(N K), no N x N matrix). The
graph is symmetrised (`graph_edges`); `graph_clusters` groups it by single linkage over its
edges or as the connected components of the mutual graph, `graph_content_groups` groups
named fragments by name and the unnamed ones on the graph (as
:func:`app.motion.clustering.content_groups` does with a matrix), `graph_medoids` picks each
group's most connected member. All deterministic.
"""

from __future__ import annotations

import numpy as np

from app.motion.clustering import _as_labels, _canonical, is_named
from app.motion.errors import ShapeError

__all__ = ["graph_clusters", "graph_content_groups", "graph_edges", "graph_medoids"]


def graph_edges(idx, dist):
    """The symmetrised K-NN graph as unique edges ``(a, b, d)``, ``a < b``, sorted by (d, a, b).

    ``idx`` (N, K) neighbour indices, ``dist`` (N, K) their SSDs; self-loops are dropped.
    Returns three (E,) arrays.
    """
    nb = np.asarray(idx, dtype=np.int64)
    N = int(nb.shape[0]) if nb.ndim == 2 else -1
    d = np.asarray(dist, dtype=np.float64)
    if nb.ndim != 2 or nb.shape[0] != N or d.shape != nb.shape:
        raise ShapeError(f"idx and dist must both have shape ({N}, K), got {nb.shape}, {d.shape}")
    if nb.size and (nb.min() < 0 or nb.max() >= N):
        raise ShapeError(f"neighbour indices must be in [0, {N - 1}]")
    if not np.isfinite(d).all() or np.any(d < 0):
        raise ShapeError("neighbour distances must be finite and non-negative")
    rows = np.repeat(np.arange(N), nb.shape[1])
    a, b, w = np.minimum(rows, nb.ravel()), np.maximum(rows, nb.ravel()), d.ravel()
    keep = a != b
    a, b, w = a[keep], b[keep], w[keep]
    order = np.lexsort((b, a, w))
    a, b, w = a[order], b[order], w[order]
    _, first = np.unique(a * N + b, return_index=True)
    first.sort()
    return a[first], b[first], w[first]


def _find(parent: np.ndarray, x: int) -> int:
    while parent[x] != x:
        parent[x] = parent[parent[x]]
        x = parent[x]
    return x


def graph_clusters(idx, dist, n_clusters: int | None = None) -> np.ndarray:
    """Content groups from a K-nearest-neighbour graph (no N x N matrix).

    ``idx[i]`` are fragment i's K nearest fragments and ``dist[i]`` their SSDs (as from
    :func:`app.motion.dtw_neighbours.ssd_neighbours`); the graph is symmetrised. With
    ``n_clusters`` the groups are single linkage over the graph's edges: edges are joined
    shortest first until ``n_clusters`` groups remain (or the graph's connected components,
    if it has more). Without it the groups are the connected components of the mutual
    graph: an edge counts only when each fragment is among the other's K nearest.

    Parameters
    ----------
    idx : array_like, shape (N, K), int
    dist : array_like, shape (N, K)
    n_clusters : int, optional
        1 <= n_clusters <= N.

    Returns
    -------
    numpy.ndarray, shape (N,), int64
        Labels numbered in order of first appearance.

    Examples
    --------
    >>> graph_clusters([[1], [0], [3], [2]], [[1.0], [1.0], [2.0], [2.0]]).tolist()
    [0, 0, 1, 1]
    >>> graph_clusters([[1], [0], [1], [2]], [[1.0], [1.0], [3.0], [2.0]], 1).tolist()
    [0, 0, 0, 0]
    """
    nb = np.asarray(idx)
    N = int(nb.shape[0]) if nb.ndim == 2 else 0
    if N < 1:
        raise ShapeError(f"idx must have shape (N >= 1, K), got {nb.shape}")
    a, b, _ = graph_edges(idx, dist)
    if n_clusters is not None and (int(n_clusters) != n_clusters or not 1 <= n_clusters <= N):
        raise ShapeError(f"n_clusters must be an integer in [1, {N}], got {n_clusters!r}")
    if n_clusters is None:
        pairs = set(zip(np.repeat(np.arange(N), nb.shape[1]).tolist(), nb.ravel().tolist(),
                        strict=True))
        mutual = np.array([(x, y) in pairs and (y, x) in pairs for x, y in zip(a, b, strict=True)],
                          dtype=bool)
        a, b = a[mutual], b[mutual]
    parent = np.arange(N)
    groups = N
    target = 1 if n_clusters is None else int(n_clusters)
    for x, y in zip(a.tolist(), b.tolist(), strict=True):
        if groups <= target:
            break
        rx, ry = _find(parent, x), _find(parent, y)
        if rx != ry:
            parent[max(rx, ry)] = min(rx, ry)
            groups -= 1
    roots = np.array([_find(parent, x) for x in range(N)])
    return _canonical(roots)


def graph_content_groups(actions, idx, dist, *, n_clusters: int | None = None) -> np.ndarray:
    """``clustering.content_groups`` from a K-NN graph: named fragments by name, the
    unnamed ones by :func:`graph_clusters` of the graph's edges between unnamed fragments.

    ``idx``/``dist`` (N, K) index all N fragments; labels as ``content_groups`` gives.

    Examples
    --------
    >>> graph_content_groups(["a", None, None], [[1], [2], [1]], [[5.0], [1.0], [1.0]]).tolist()
    [0, 1, 1]
    """
    actions = list(actions)
    named = [is_named(a) for a in actions]
    names = sorted({a.strip() for a, ok in zip(actions, named, strict=True) if ok})
    index = {n: k for k, n in enumerate(names)}
    out = np.array([index[a.strip()] if ok else -1 for a, ok in zip(actions, named, strict=True)],
                   dtype=np.int64)
    unnamed = np.flatnonzero(~np.asarray(named, dtype=bool))
    if unnamed.size == 1:
        out[unnamed] = len(names)
    elif unnamed.size:
        nb = np.asarray(idx, dtype=np.int64)
        d = np.asarray(dist, dtype=np.float64)
        pos = np.full(len(actions), -1)
        pos[unnamed] = np.arange(unnamed.size)
        sub = pos[nb[unnamed]]  # neighbours outside the unnamed set become self-loops
        own = np.arange(unnamed.size)[:, None]
        sub = np.where(sub < 0, own, sub)
        k = None if n_clusters is None else min(int(n_clusters), int(unnamed.size))
        out[unnamed] = len(names) + graph_clusters(sub, d[unnamed], n_clusters=k)
    return out


def graph_medoids(idx, dist, labels) -> np.ndarray:
    """The medoid of each group on a K-NN graph: the member with the most graph neighbours
    in its group, ties by the smallest summed SSD to them, then by index.

    Returns the medoid of each label value in increasing order (as ``clustering.medoids``).
    """
    nb = np.asarray(idx, dtype=np.int64)
    N = int(nb.shape[0])
    lab = _as_labels(labels, N)
    a, b, w = graph_edges(idx, dist)
    inside = lab[a] == lab[b]
    deg = np.bincount(a[inside], minlength=N) + np.bincount(b[inside], minlength=N)
    tot = np.bincount(a[inside], w[inside], N) + np.bincount(b[inside], w[inside], N)
    out = []
    for c in np.unique(lab):
        members = np.flatnonzero(lab == c)
        best = np.lexsort((members, tot[members], -deg[members]))[0]
        out.append(members[best])
    return np.array(out, dtype=np.int64)
