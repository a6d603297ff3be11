"""Exact K nearest neighbours by SSD (paper eq. 3) without all pairs: ``ssd_neighbours``.

For each query the candidates are visited in the order of a cheap distance between
length-normalised summaries (`app.motion.template_filter.summaries`; only an order:
exactness never depends on it). A candidate is skipped when a lower bound of its SSD already
exceeds the current K-th best, else its DP runs four rows at a time and is abandoned as soon
as a row's minimum exceeds that value: every warping path crosses every row, the costs are
non-negative, and a row's minimum never falls below the minimum of the row above it, so the
final SSD is at least every row minimum. The SSD, its normalisation and the shared kernels
are those of `app.motion.dtw` and `app.motion.dtw_kernels`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from numba import njit, prange

from app.motion.dtw import _as_sequences, _single_threaded_blas, _stacked
from app.motion.dtw_kernels import _first_row, _four_rows, _gram_rows, _one_row
from app.motion.errors import ShapeError
from app.motion.template_filter import summaries

__all__ = ["ssd_neighbours", "SUMMARY_FRAMES", "BOX_SEGMENTS", "QUERY_CHUNK"]

#: Frames of the length-normalised summary that orders the candidates.
SUMMARY_FRAMES = 8
#: Time segments of a fragment whose bounding boxes give the lower bound.
BOX_SEGMENTS = 4
#: Queries whose candidate orders are formed together (one (Q, N) array).
QUERY_CHUNK = 256


@njit(cache=True, nogil=True)
def _sqdist(X, a, b):  # pragma: no cover - compiled
    s = 0.0
    for d in range(X.shape[1]):
        v = X[a, d] - X[b, d]
        s += v * v
    return s


@njit(cache=True, nogil=True)
def _box_bound(X, oi, Ti, oj, Tj, lo, hi, j, thr):  # pragma: no cover - compiled
    """Lower bound of the raw SSD of fragment rows X[oi:oi+Ti] against fragment ``j``.

    Every row of the table holds a path cell: rows 0 and Ti-1 hold (0, 0) and
    (Ti-1, Tj-1) exactly, every other row p at least the squared distance of frame p to
    the nearest of the bounding boxes ``lo[j, s], hi[j, s]`` of j's time segments. Stops
    early once the sum exceeds ``thr``.
    """
    if Ti == 1:
        s = _sqdist(X, oi, oj)
        if Tj > 1:
            s += _sqdist(X, oi, oj + Tj - 1)
        return s
    s = _sqdist(X, oi, oj) + _sqdist(X, oi + Ti - 1, oj + Tj - 1)
    S = lo.shape[1]
    D = X.shape[1]
    for p in range(1, Ti - 1):
        best = np.inf
        for g in range(S):
            b = 0.0
            for d in range(D):
                v = X[oi + p, d]
                u = lo[j, g, d] - v
                if u > 0.0:
                    b += u * u
                else:
                    u = v - hi[j, g, d]
                    if u > 0.0:
                        b += u * u
            if b < best:
                best = b
        s += best
        if s > thr:
            return s
    return s


@njit(cache=True, nogil=True)
def _row_min(r):  # pragma: no cover - compiled
    m = r[0]
    for q in range(1, r.shape[0]):
        if r[q] < m:
            m = r[q]
    return m


@njit(cache=True, nogil=True)
def _pair_abandon(X, sq, oi, Ti, oj, Tj, B, thr):  # pragma: no cover - compiled
    """Raw SSD of X[oi:oi+Ti] against X[oj:oj+Tj], or inf once a row minimum exceeds thr.

    Five rolling rows in ``B`` (shape (5, >= Tj)); the products four rows at a time.
    """
    sy = sq[oj : oj + Tj]
    r0 = B[0, :Tj]
    _gram_rows(X, oi, 1, X, oj, Tj, B)
    _first_row(r0, sq[oi], sy)
    if _row_min(r0) > thr:
        return np.inf
    p = 1
    while p < Ti:
        n = 4 if p + 4 <= Ti else 1
        _gram_rows(X, oi + p, n, X, oj, Tj, B[1:])
        if n == 4:
            _four_rows(r0, B[1, :Tj], B[2, :Tj], B[3, :Tj], B[4, :Tj],
                       sq[oi + p], sq[oi + p + 1], sq[oi + p + 2], sq[oi + p + 3], sy)
        else:
            _one_row(r0, B[1, :Tj], sq[oi + p], sy)
        r0[:] = B[n, :Tj]
        p += n
        if _row_min(r0) > thr:
            return np.inf
    return r0[Tj - 1]


@njit(parallel=True, cache=True)
def _knn_rows(X, sq, offsets, lengths, lo, hi, queries, order, k, normalise,
              out_idx, out_val, stats):  # pragma: no cover - compiled
    """K nearest neighbours of each query fragment, candidates in the given order.

    ``out_idx[r], out_val[r]`` get the neighbours of ``queries[r]`` sorted by (SSD, index);
    ``stats[r]`` counts the (bounded, started, finished) DPs.
    """
    tmax = 0
    for t in range(lengths.shape[0]):
        if lengths[t] > tmax:
            tmax = lengths[t]
    for r in prange(queries.shape[0]):
        i = queries[r]
        oi = offsets[i]
        Ti = lengths[i]
        B = np.empty((5, tmax))
        bv = np.full(k, np.inf)
        bi = np.full(k, -1, dtype=np.int64)
        n_lb = 0
        n_dp = 0
        n_full = 0
        for c in range(order.shape[1]):
            j = order[r, c]
            if j == i:
                continue
            oj = offsets[j]
            Tj = lengths[j]
            f = 2.0 / (Ti + Tj) if normalise else 1.0
            kth = bv[k - 1]
            # a candidate only enters with (value, index) below the K-th: raw <= kth / f,
            # widened by a relative 1e-12 so rounding never prunes an entrant
            thr = kth / f * (1.0 + 1e-12) if kth < np.inf else np.inf
            if thr < np.inf:
                n_lb += 1
                if _box_bound(X, oi, Ti, oj, Tj, lo, hi, j, thr) > thr:
                    continue
                if _box_bound(X, oj, Tj, oi, Ti, lo, hi, i, thr) > thr:
                    continue
            n_dp += 1
            raw = _pair_abandon(X, sq, oi, Ti, oj, Tj, B, thr)
            if raw == np.inf:
                continue
            n_full += 1
            v = raw * f
            if v < kth or (v == kth and j < bi[k - 1]):
                pos = k - 1
                while pos > 0 and (bv[pos - 1] > v or (bv[pos - 1] == v and bi[pos - 1] > j)):
                    bv[pos] = bv[pos - 1]
                    bi[pos] = bi[pos - 1]
                    pos -= 1
                bv[pos] = v
                bi[pos] = j
        out_idx[r] = bi
        out_val[r] = bv
        stats[r, 0] = n_lb
        stats[r, 1] = n_dp
        stats[r, 2] = n_full


def _segment_boxes(X: np.ndarray, offsets, lengths, segments: int):
    """Per fragment and time segment the lower and upper corner of its frames' bounding box."""
    N, D = lengths.shape[0], X.shape[1]
    lo = np.empty((N, segments, D))
    hi = np.empty((N, segments, D))
    for n in range(N):
        F = X[offsets[n] : offsets[n] + lengths[n]]
        edges = np.linspace(0, lengths[n], segments + 1).round().astype(np.int64)
        for g in range(segments):
            a, b = edges[g], max(edges[g + 1], edges[g] + 1)
            a = min(a, lengths[n] - 1)
            lo[n, g] = F[a:b].min(axis=0)
            hi[n, g] = F[a:b].max(axis=0)
    return lo, hi


def ssd_neighbours(
    seqs: Sequence,
    k: int,
    *,
    rows: Sequence[int] | None = None,
    normalise: bool = True,
    progress: Callable[[int, int], None] | None = None,
    return_stats: bool = False,
):
    """Exact ``k`` nearest neighbours by SSD of each fragment, without all pairs.

    Parameters
    ----------
    seqs : sequence of array_like, each shape (T_n, D)
        The fragments (as for ``ssd_matrix``).
    k : int
        Neighbours per fragment, 1 <= k <= N - 1.
    rows : sequence of int, optional
        Only these fragments' neighbours (among all N); default all. Lets a job split the
        work over chunks of rows; the result of a row does not depend on the split.
    normalise : bool, default True
        As in ``ssd``.
    progress : callable, optional
        ``progress(done_rows, total_rows)`` after each chunk of ``QUERY_CHUNK`` rows.
    return_stats : bool, default False
        Also return an (R, 3) int64 array: per row the candidates bounded, the DPs started
        and the DPs run to the end.

    Returns
    -------
    idx : numpy.ndarray, shape (R, k), int64
        Neighbour indices of each row, nearest first, ties by index (as
        ``clustering.content_neighbours`` on the full matrix).
    dist : numpy.ndarray, shape (R, k), float64
        Their SSDs (equal to ``ssd_matrix`` entries up to rounding).

    Raises
    ------
    ShapeError
        As ``ssd_matrix``; also for k or rows out of range.
    """
    arrays = _as_sequences(seqs, at_least=2)
    N = len(arrays)
    if int(k) != k or not 1 <= k <= N - 1:
        raise ShapeError(f"k must be an integer in [1, {N - 1}], got {k!r}")
    k = int(k)
    queries = np.arange(N, dtype=np.int64) if rows is None else np.asarray(rows, dtype=np.int64)
    if queries.ndim != 1 or (queries.size and (queries.min() < 0 or queries.max() >= N)):
        raise ShapeError(f"rows must be fragment indices in [0, {N - 1}]")
    lengths, offsets, Xall, sq = _stacked(arrays)
    lo, hi = _segment_boxes(Xall, offsets, lengths, BOX_SEGMENTS)
    summ = summaries([Xall[offsets[n] : offsets[n + 1]] for n in range(N)], SUMMARY_FRAMES)
    s2 = np.einsum("ij,ij->i", summ, summ)
    R = queries.size
    idx = np.empty((R, k), dtype=np.int64)
    dist = np.empty((R, k))
    stats = np.zeros((R, 3), dtype=np.int64)
    with _single_threaded_blas():
        for a in range(0, R, QUERY_CHUNK):
            b = min(a + QUERY_CHUNK, R)
            q = queries[a:b]
            cheap = s2[q, None] + s2[None, :] - 2.0 * (summ[q] @ summ.T)
            order = np.argsort(cheap, axis=1, kind="stable").astype(np.int64)
            _knn_rows(Xall, sq, offsets, lengths, lo, hi, q, order, k, normalise,
                      idx[a:b], dist[a:b], stats[a:b])
            if progress is not None:
                progress(b, R)
    if return_stats:
        return idx, dist, stats
    return idx, dist
