"""A content metric learned from fragments whose contents are known.

The SSD of eq. 3 weights every feature dimension alike, so a style that moves the arms
far from where another style holds them looks like another content. When the database's
fragments carry content labels (the action names an expert gave them), the pose
differences along optimal eq. 3 paths can be split into

- *within-content* differences ``W``: the same action in two styles, and
- *between-content* differences ``B``: two different actions,

and the features can be re-weighted so the squared distance counts each direction by how
much more it separates contents than it varies within one. With
``W_r = W + r * diag(W)`` (``r`` the ``regularisation``: shrinkage towards the
per-dimension spread, which keeps the map independent of each dimension's units), and
``W_r^{-1/2} B W_r^{-1/2} = U diag(mu) U^T``, the transform is
``T = W_r^{-1/2} U diag(sqrt(mu))``: a difference ``d`` costs ``|d T|^2``, the sum over
directions of ``mu`` times its squared length measured against the within-content spread.
It is a linear map of each frame, so the SSD, the DTW paths of eq. 3-5 and the
connected-word segmentation keep their form; only the frame distance changes.

Measured on the Bandai corpus (whole bow, bye and guide clips of 11 styles as the database,
the 12th style's clips concatenated as the input, all 12 styles in two orders = 24
inputs, scored by `app.motion.segmentation_scoring`: a boundary is right inside the
standing pause between two clips or within 3 frames of it): the segmentation gets the
right content sequence for 19 inputs and also every boundary right for 13, against 13 and
9 with the unweighted features. Shrinking ``W`` towards ``(tr W / D) I`` instead gave 17
and 12 there, and on features of very different scales it drowns the small content
directions. Whitening by ``W`` alone (``mu`` = 1) was worse (7 and 4): the directions
where styles differ most are also where contents differ. See
``tests/motion/test_segmentation.py``.

Pairs are sampled so the cost stays linear in the number of fragments: each fragment is
aligned with at most ``pairs_per_fragment`` fragments of its own content and as many of
others, drawn with a seeded generator.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from app.motion.dtw import ssd_path
from app.motion.errors import ShapeError

__all__ = ["DEFAULT_REGULARISATION", "aligned_scatter", "can_learn", "learn_content_metric"]

#: ``r`` in ``W + r * diag(W)``; on the Bandai inputs above (right sequences / boundaries
#: of 24) 0.1 gave 17 / 8, 0.3 17 / 9, 1 19 / 13, 3 17 / 11 and 10 16 / 10.
DEFAULT_REGULARISATION = 1.0
DEFAULT_PAIRS_PER_FRAGMENT = 8


def can_learn(labels: Sequence) -> bool:
    """True when ``labels`` name at least two contents and one of them twice: the least
    needed for both kinds of differences."""
    values, counts = np.unique(np.asarray([str(x) for x in labels]), return_counts=True)
    return len(values) >= 2 and bool((counts >= 2).any())


def _pairs(labels: np.ndarray, per_fragment: int, rng: np.random.Generator) -> list:
    pairs: set[tuple[int, int]] = set()
    n = len(labels)
    for i in range(n):
        same = np.flatnonzero((labels == labels[i]) & (np.arange(n) != i))
        other = np.flatnonzero(labels != labels[i])
        for pool in (same, other):
            take = rng.permutation(pool)[:per_fragment]
            pairs.update((min(i, int(j)), max(i, int(j))) for j in take)
    return sorted(pairs)


def aligned_scatter(
    features: Sequence,
    labels: Sequence,
    *,
    pairs_per_fragment: int = DEFAULT_PAIRS_PER_FRAGMENT,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """Mean outer products of frame differences along optimal eq. 3 paths.

    Parameters
    ----------
    features : sequence of (T_k, D) arrays
        Content features of the fragments.
    labels : sequence
        One content label per fragment (compared as strings).
    pairs_per_fragment : int
        Same-content and other-content partners aligned per fragment (at most).
    seed : int
        Seed of the partner draw.

    Returns
    -------
    W, B : (D, D) arrays
        Within-content and between-content scatter, each averaged over path points.
    """
    feats = [np.ascontiguousarray(np.asarray(X, dtype=np.float64)) for X in features]
    lab = np.asarray([str(x) for x in labels])
    if len(feats) != len(lab):
        raise ShapeError(f"{len(feats)} fragments but {len(lab)} content labels")
    if not can_learn(lab):
        raise ShapeError(
            "a content metric needs at least two contents and two fragments of one of them"
        )
    if pairs_per_fragment < 1:
        raise ShapeError(f"pairs_per_fragment must be >= 1, got {pairs_per_fragment}")
    D = feats[0].shape[1]
    scatter = {True: np.zeros((D, D)), False: np.zeros((D, D))}
    points = {True: 0, False: 0}
    for i, j in _pairs(lab, pairs_per_fragment, np.random.default_rng(seed)):
        path = ssd_path(feats[i], feats[j])[1]
        d = feats[i][path[:, 0]] - feats[j][path[:, 1]]
        same = bool(lab[i] == lab[j])
        scatter[same] += d.T @ d
        points[same] += len(d)
    return scatter[True] / points[True], scatter[False] / points[False]


def learn_content_metric(
    features: Sequence,
    labels: Sequence,
    *,
    regularisation: float = DEFAULT_REGULARISATION,
    pairs_per_fragment: int = DEFAULT_PAIRS_PER_FRAGMENT,
    seed: int = 0,
) -> np.ndarray:
    """The (D, D) transform ``T`` of the module notes: use ``X @ T`` instead of ``X``.

    Raises
    ------
    ShapeError
        For fewer than two contents, no content with two fragments, label count
        different from the fragment count, or a negative ``regularisation``.
    """
    if not regularisation >= 0:
        raise ShapeError(f"regularisation must be >= 0, got {regularisation}")
    W, B = aligned_scatter(features, labels, pairs_per_fragment=pairs_per_fragment, seed=seed)
    spread = np.diag(W).copy()
    floor = max(float(spread.max()), 1.0) * 1e-9  # dimensions that never vary
    spread = np.maximum(spread, floor)
    w, V = np.linalg.eigh(W + regularisation * np.diag(spread))
    w = np.maximum(w, floor)
    inv_sqrt = (V / np.sqrt(w)) @ V.T
    mu, U = np.linalg.eigh(inv_sqrt @ B @ inv_sqrt)
    return np.ascontiguousarray(inv_sqrt @ U * np.sqrt(np.clip(mu, 0.0, None)))
