"""Content groups from an SSD matrix (paper sec. 4 and 8).

The paper clusters its 60 fragments into 5 content groups with the SSD criterion. Here the
input is any symmetric (N, N) dissimilarity matrix, normally
:func:`app.motion.dtw.ssd_matrix` of content features (see :func:`matching_features`).

- :func:`cluster_by_ssd` runs k-medoids (alternating assignment / medoid update from
  k-medoids++ starts, several seeded restarts, best total cost kept). When the number of
  groups is not given it is chosen by the mean silhouette over k = 2 .. ``max_clusters``.
- :func:`content_groups` groups fragments by their action names where they have one and
  clusters only the unnamed ones by SSD (a name is the ground truth a clustering guesses).
- `app.motion.graph_clustering` does the same from a K-nearest-neighbour graph
  (``dtw_neighbours.ssd_neighbours``) when the fragments are too many for an N x N matrix.
- :func:`medoids` gives each group's most central fragment, :func:`content_neighbours` the
  K fragments nearest one fragment, :func:`matching_threshold` an SSD value separating
  "same content" from "different content" for a clustering.

All functions are deterministic for a given ``seed``.

Content features for matching whole takes
-----------------------------------------
:func:`matching_features` turns pose arrays into the vectors whose SSD is clustered. It
moves every joint into a chart shared by all fragments (exponential maps of the rotation
relative to the joint's chordal-mean rotation over the whole set; see
:mod:`app.motion.interpolation`), so a joint near 180 degrees cannot sit on different
exponential-map branches in different takes. With ``standardise=True`` (the default) it
then removes each fragment's mean pose and divides by its RMS deviation: a style shows
strongly as a constant posture offset (hunched, arms held in) and as the amplitude of the
movement, the content as the shape of the movement. On the Bandai corpus this raises the
content purity of 5-group clustering of whole takes from about 0.5 (raw exponential maps)
to about 0.7; see ``tests/motion/test_clustering.py`` for the measured figures.

Alternatives measured on the same 60 takes (walk, bow, bye, byebye, guide x 12 styles;
purity of 5 k-medoids groups / 1-NN accuracy), none reaching 0.9: joint positions in the
body-root heading frame divided by body size, 0.62 / 0.62 (standardised as above 0.78 /
0.75); unit bone directions 0.60 / 0.70 (standardised 0.73 / 0.73); shoulder-to-hand,
hip-to-toe and hips-to-head vectors weighted by their variance in the take 0.77 / 0.78;
joints weighted by their variance 0.72 / 0.87; dropping rest frames near the first and
last pose 0.68-0.73 / 0.87; a velocity term 0.70-0.72 / 0.83; subtracting the rest pose
instead of the mean 0.72-0.73 / 0.82-0.88; normalising each limb's amplitude 0.55-0.73;
grouping the SSD matrix after local scaling, spectrally, by shared neighbours or by
average linkage at most 0.80. The 36 gesture takes alone (bye, byebye, guide) give 1-NN
0.78 and 3-group purity 0.58: the style changes the arm configuration (forearm raised
overhead, held forward at chest height, or hands kept at the chest) more than the
content does, and in several styles byebye never raises the left forearm.
"""

from __future__ import annotations

import numpy as np

from app.motion import pose
from app.motion.charts import joint_charts, to_chart
from app.motion.errors import ShapeError

__all__ = [
    "cluster_by_ssd",
    "content_groups",
    "is_named",
    "medoids",
    "content_neighbours",
    "matching_threshold",
    "silhouette",
    "matching_features",
]

#: Restarts of k-medoids from different k-medoids++ seeds.
N_RESTARTS = 10
#: Upper bound on alternating iterations per restart.
MAX_ITER = 100


def _as_matrix(D) -> np.ndarray:
    try:
        A = np.asarray(D, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"D must be a numeric (N, N) matrix: {exc}") from exc
    if A.ndim != 2 or A.shape[0] != A.shape[1] or A.shape[0] < 1:
        raise ShapeError(f"D must have shape (N, N) with N >= 1, got {A.shape}")
    if not np.isfinite(A).all():
        raise ShapeError("D has non-finite values")
    if np.any(A < 0):
        raise ShapeError("D must be non-negative")
    if not np.allclose(A, A.T, rtol=1e-9, atol=1e-12 * max(1.0, float(A.max()))):
        raise ShapeError("D must be symmetric")
    return A


def _as_labels(labels, N: int) -> np.ndarray:
    lab = np.asarray(labels)
    if lab.shape != (N,) or not np.issubdtype(lab.dtype, np.integer):
        raise ShapeError(f"labels must be {N} integers, got shape {lab.shape}")
    return lab.astype(np.int64)


def _canonical(labels: np.ndarray) -> np.ndarray:
    """Renumber labels 0, 1, ... in order of first appearance."""
    _, first, inverse = np.unique(labels, return_index=True, return_inverse=True)
    order = np.argsort(np.argsort(first))
    return order[inverse].astype(np.int64)


def silhouette(D, labels) -> float:
    """Mean silhouette coefficient of a clustering under dissimilarities D.

    Parameters
    ----------
    D : array_like, shape (N, N)
        Symmetric dissimilarities.
    labels : array_like, shape (N,), int

    Returns
    -------
    float
        In [-1, 1]; 0 when there is a single cluster. Members of singleton clusters
        score 0 (the usual convention).
    """
    D = _as_matrix(D)
    lab = _as_labels(labels, D.shape[0])
    ks = np.unique(lab)
    if ks.size < 2:
        return 0.0
    onehot = (lab[:, None] == ks[None, :]).astype(np.float64)  # (N, K)
    sizes = onehot.sum(axis=0)
    sums = D @ onehot  # (N, K): summed dissimilarity to each cluster
    own = np.searchsorted(ks, lab)
    n_own = sizes[own]
    a = np.where(n_own > 1, sums[np.arange(lab.size), own] / np.maximum(n_own - 1, 1), 0.0)
    mean_other = sums / sizes[None, :]
    mean_other[np.arange(lab.size), own] = np.inf
    b = mean_other.min(axis=1)
    denom = np.maximum(a, b)
    s = np.where((n_own > 1) & (denom > 0), (b - a) / np.where(denom > 0, denom, 1.0), 0.0)
    return float(s.mean())


def _kmedoids_once(D: np.ndarray, k: int, rng: np.random.Generator):
    N = D.shape[0]
    # k-medoids++ seeding
    centres = [int(rng.integers(N))]
    closest = D[centres[0]].copy()
    for _ in range(1, k):
        w = closest**2
        total = w.sum()
        if total <= 0:
            remaining = np.setdiff1d(np.arange(N), centres)
            c = int(rng.choice(remaining))
        else:
            c = int(rng.choice(N, p=w / total))
        centres.append(c)
        closest = np.minimum(closest, D[c])
    med = np.array(centres, dtype=np.int64)
    labels = np.argmin(D[:, med], axis=1)
    for _ in range(MAX_ITER):
        new = med.copy()
        for c in range(k):
            members = np.flatnonzero(labels == c)
            if members.size:
                within = D[np.ix_(members, members)].sum(axis=1)
                new[c] = members[np.argmin(within)]
        new_labels = np.argmin(D[:, new], axis=1)
        if np.array_equal(new, med) and np.array_equal(new_labels, labels):
            break
        med, labels = new, new_labels
    cost = float(D[np.arange(N), med[labels]].sum())
    return cost, labels


def _kmedoids(D: np.ndarray, k: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    best_cost, best = np.inf, None
    for _ in range(N_RESTARTS):
        cost, labels = _kmedoids_once(D, k, rng)
        if cost < best_cost - 1e-12 * max(1.0, abs(best_cost) if np.isfinite(best_cost) else 1):
            best_cost, best = cost, labels
    return _canonical(best)


def cluster_by_ssd(
    D, n_clusters: int | None = None, *, seed: int = 0, max_clusters: int = 12
) -> np.ndarray:
    """Cluster fragments into content groups by their SSD matrix.

    Parameters
    ----------
    D : array_like, shape (N, N)
        Symmetric non-negative SSD matrix (zero diagonal), e.g. from ``ssd_matrix``.
    n_clusters : int, optional
        Number of groups, 1 <= n_clusters <= N. Default: the k in
        2 .. min(max_clusters, N - 1) with the largest mean silhouette (1 for N < 3).
    seed : int, default 0
        Seed of the k-medoids++ starts.
    max_clusters : int, default 12
        Largest k tried when choosing automatically.

    Returns
    -------
    numpy.ndarray, shape (N,), int64
        Group labels 0 .. k-1, numbered in order of first appearance.

    Raises
    ------
    ShapeError
        If D is not a finite, symmetric, non-negative square matrix or n_clusters is
        out of range.

    Examples
    --------
    >>> D = [[0, 1, 9, 9], [1, 0, 9, 9], [9, 9, 0, 1], [9, 9, 1, 0]]
    >>> cluster_by_ssd(D).tolist()
    [0, 0, 1, 1]
    """
    D = _as_matrix(D)
    N = D.shape[0]
    if n_clusters is not None:
        k = int(n_clusters)
        if k != n_clusters or not 1 <= k <= N:
            raise ShapeError(f"n_clusters must be an integer in [1, {N}], got {n_clusters!r}")
        if k == 1:
            return np.zeros(N, dtype=np.int64)
        return _kmedoids(D, k, seed)
    if N < 3:
        return np.zeros(N, dtype=np.int64)
    best_score, best = -np.inf, None
    for k in range(2, min(int(max_clusters), N - 1) + 1):
        labels = _kmedoids(D, k, seed)
        score = silhouette(D, labels)
        if score > best_score + 1e-12:
            best_score, best = score, labels
    return best


def is_named(action) -> bool:
    """Whether ``action`` is a content name (not None, not empty or blank)."""
    return isinstance(action, str) and bool(action.strip())


def content_groups(
    actions, D_unnamed=None, *, n_clusters: int | None = None, seed: int = 0
) -> np.ndarray:
    """Content group of each fragment: its action name when it has one, else an SSD cluster.

    Fragments with a name (see :func:`is_named`) are grouped by that name, one group per
    distinct name; a clustering would only guess that grouping and can merge two actions
    (Bandai's bow and bye end up in one cluster). The unnamed fragments are clustered
    among themselves by :func:`cluster_by_ssd` and never share a group with a named one.

    Parameters
    ----------
    actions : sequence of str or None, length N
    D_unnamed : array_like, shape (U, U), optional
        SSD matrix of the U unnamed fragments, in their order in ``actions``; needed only
        when U >= 2.
    n_clusters : int, optional
        Groups of the unnamed fragments (capped at U); default chosen by silhouette.
    seed : int
        Seed of the k-medoids starts.

    Returns
    -------
    numpy.ndarray, shape (N,), int64
        Labels: the sorted distinct names are 0 .. A-1, the unnamed clusters A, A+1, ...

    Examples
    --------
    >>> content_groups(["bye", "bow", "bye"]).tolist()
    [1, 0, 1]
    >>> content_groups(["walk", None, None], [[0, 9], [9, 0]], n_clusters=2).tolist()
    [0, 1, 2]
    """
    actions = list(actions)
    named = [is_named(a) for a in actions]
    names = sorted({a.strip() for a, ok in zip(actions, named, strict=True) if ok})
    index = {n: k for k, n in enumerate(names)}
    out = np.empty(len(actions), dtype=np.int64)
    unnamed = [r for r, ok in enumerate(named) if not ok]
    for r, (a, ok) in enumerate(zip(actions, named, strict=True)):
        if ok:
            out[r] = index[a.strip()]
    if len(unnamed) == 1:
        out[unnamed[0]] = len(names)
    elif unnamed:
        if D_unnamed is None:
            raise ShapeError(f"{len(unnamed)} fragments have no action name: need their SSD matrix")
        D = _as_matrix(D_unnamed)
        if D.shape[0] != len(unnamed):
            raise ShapeError(
                f"D_unnamed must be ({len(unnamed)}, {len(unnamed)}) for the unnamed "
                f"fragments, got {D.shape}"
            )
        k = None if n_clusters is None else min(int(n_clusters), len(unnamed))
        out[unnamed] = len(names) + cluster_by_ssd(D, n_clusters=k, seed=seed)
    return out


def medoids(D, labels) -> np.ndarray:
    """Index of the medoid (smallest summed SSD to its group) of each group.

    Parameters
    ----------
    D : array_like, shape (N, N)
    labels : array_like, shape (N,), int

    Returns
    -------
    numpy.ndarray, shape (K,), int64
        ``out[c]`` is the medoid of the c-th smallest label value.

    Examples
    --------
    >>> D = [[0, 1, 2], [1, 0, 1], [2, 1, 0]]
    >>> medoids(D, [0, 0, 0]).tolist()
    [1]
    """
    D = _as_matrix(D)
    lab = _as_labels(labels, D.shape[0])
    out = []
    for c in np.unique(lab):
        members = np.flatnonzero(lab == c)
        within = D[np.ix_(members, members)].sum(axis=1)
        out.append(members[np.argmin(within)])
    return np.array(out, dtype=np.int64)


def content_neighbours(D, i: int, k: int) -> np.ndarray:
    """The ``k`` fragments with the smallest SSD to fragment ``i`` (itself excluded).

    Parameters
    ----------
    D : array_like, shape (N, N)
    i : int
        Fragment index, 0 <= i < N.
    k : int
        Number of neighbours, 0 <= k <= N - 1.

    Returns
    -------
    numpy.ndarray, shape (k,), int64
        Nearest first; ties broken by index.

    Examples
    --------
    >>> D = [[0, 3, 1], [3, 0, 2], [1, 2, 0]]
    >>> content_neighbours(D, 0, 2).tolist()
    [2, 1]
    """
    D = _as_matrix(D)
    N = D.shape[0]
    if int(i) != i or not 0 <= i < N:
        raise ShapeError(f"fragment index must be in [0, {N - 1}], got {i!r}")
    if int(k) != k or not 0 <= k <= N - 1:
        raise ShapeError(f"k must be an integer in [0, {N - 1}], got {k!r}")
    others = np.delete(np.arange(N), int(i))
    order = np.lexsort((others, D[int(i), others]))
    return others[order[: int(k)]].astype(np.int64)


def matching_threshold(D, labels) -> float:
    """An SSD threshold separating same-group from different-group pairs.

    The midpoint between the largest SSD from a fragment to its own group's medoid and
    the smallest SSD between two different groups' members; when the groups overlap
    (the first exceeds the second) the midpoint of the two medians is returned instead.

    Parameters
    ----------
    D : array_like, shape (N, N)
    labels : array_like, shape (N,), int

    Returns
    -------
    float
        ``ssd < threshold`` means "similar content" (paper sec. 4).
    """
    D = _as_matrix(D)
    lab = _as_labels(labels, D.shape[0])
    if np.unique(lab).size < 2:
        raise ShapeError("matching_threshold needs at least two groups")
    med = medoids(D, lab)
    ks = np.unique(lab)
    to_medoid = D[np.arange(lab.size), med[np.searchsorted(ks, lab)]]
    between = D[lab[:, None] != lab[None, :]]
    within_max, between_min = float(to_medoid.max()), float(between.min())
    if within_max < between_min:
        return 0.5 * (within_max + between_min)
    return 0.5 * (float(np.median(to_medoid)) + float(np.median(between)))


def matching_features(poses, *, weights=None, standardise: bool = True) -> list[np.ndarray]:
    """Content features of a set of fragments for ``ssd_matrix`` (module notes).

    Parameters
    ----------
    poses : sequence of array_like, each shape (F_k, 3J + 4)
        Pose arrays from :func:`app.motion.pose.encode`, one skeleton.
    weights : array_like, shape (J,), optional
        Per-joint weights as in :func:`app.motion.pose.content_features`.
    standardise : bool, default True
        Remove each fragment's mean and divide by its RMS deviation from it.

    Returns
    -------
    list of numpy.ndarray, each shape (F_k, 3J)
    """
    arrays = list(poses)
    charts = joint_charts(arrays)
    out = []
    for P in arrays:
        X = pose.content_features(to_chart(P, charts), weights)
        if standardise:
            X = X - X.mean(axis=0)
            rms = float(np.sqrt(np.mean(np.einsum("ij,ij->i", X, X))))
            if rms > 0.0:
                X /= rms
        out.append(np.ascontiguousarray(X))
    return out

