"""Exact K nearest neighbours by SSD (paper eq. 3) without all pairs: ``ssd_neighbours``
among a set of fragments, ``nearest_fragments`` of the set to other sequences.

Every bound below is a lower bound of a candidate's raw SSD, so a candidate is skipped only
when it cannot enter the K best; the order of the candidates changes the work, never the
result.

* The frames are rotated onto their principal axes (an orthogonal map, which leaves every
  frame distance unchanged) and only the first `REDUCED_DIMS` coordinates are kept for the
  bounds: a squared distance over some coordinates is at most the one over all of them.
* Candidates are visited first in the order of a distance between length-normalised
  summaries of the reduced frames (`app.motion.resampling.summaries`), the `FIRST`
  nearest of them, then the others in index order; so the K-th best is small early.
* Every warping path holds the cells (0, 0) and (T_i - 1, T_j - 1) and one cell of every row
  in between. A middle frame of one fragment is at least as far from its cell as from the
  nearest time-segment bounding box of the other (`BOX_SEGMENTS` boxes), and at least as
  far as its own segment's box is from that box; both directions are bounded. The cascade:
  segment boxes against the other's whole box, segment boxes against segment boxes, frames
  against segment boxes, then the DP on the reduced frames, then the exact DP. The two box
  bounds take the end cells' cost on the principal coordinates of the first and last frames
  (kept apart, a few MB), so the candidates they skip (most of them) never touch the frames.
* Both DPs are the same kernel (`_pair_abandon`: products in 4 x 4 register blocks, four
  rows of the recurrence at once) and are abandoned as soon as a row's minimum exceeds the
  K-th best: the costs are non-negative, so the final SSD is at least every row minimum.
  The reduced DP forms its costs from the principal coordinates' products with both
  squared norms shrunk by `REDUCED_SHRINK`, which keeps every cost at or below the true
  one despite rounding (measured 1.4-1.7x the rows per CPU second of a one-row DP on the
  coordinate differences, same neighbours).

The exact SSD, its normalisation and its recurrence kernels are those of `app.motion.dtw`
and `app.motion.dtw_kernels`; `ssd_neighbours` equals the neighbours read off
``ssd_matrix`` (tests) at O(N K) memory. `prepare_neighbours` builds the bound data once
when the rows are asked for in several calls.

The cascade compares a query (side A) with a candidate (side B). For ``ssd_neighbours`` both
sides are the fragment set; for ``nearest_fragments`` side A is the queries' bound data
(`prepare_queries`), centred and rotated like the fragments, so every bound holds as it
does between two fragments.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from app.motion.dtw import _as_sequences, _single_threaded_blas, _stacked
from app.motion.dtw_kernels import _first_row, _four_rows, _gram_rows, _one_row
from app.motion.errors import ShapeError
from app.motion.resampling import summaries

__all__ = [
    "BOX_SEGMENTS",
    "FIRST",
    "NeighbourData",
    "QUERY_CHUNK",
    "REDUCED_DIMS",
    "STAT_COLUMNS",
    "SUMMARY_FRAMES",
    "nearest_fragments",
    "prepare_neighbours",
    "prepare_queries",
    "ssd_neighbours",
]

#: Frames of the length-normalised summary that orders the candidates.
SUMMARY_FRAMES = 8
#: Time segments of a fragment whose bounding boxes give the lower bounds.
BOX_SEGMENTS = 4
#: Principal coordinates kept for the bounds (all of them when the frames have fewer).
REDUCED_DIMS = 16
#: Candidates visited first, nearest by summary.
FIRST = 48
#: Queries whose candidate orders are formed together (one (Q, N) array).
QUERY_CHUNK = 256
#: Per-row counters returned with ``return_stats``.
STAT_COLUMNS = (
    "candidates", "skipped by box bounds", "skipped by frame bound", "reduced DPs",
    "reduced DPs abandoned", "exact DPs", "exact DPs abandoned", "exact DP cells",
)
#: Bounds are compared with the threshold widened by this relative margin, so that rounding
#: in the rotation never prunes a candidate whose SSD ties the K-th best.
BOUND_SLACK = 1e-9
#: The reduced DP forms its costs as |a|^2 + |b|^2 - 2 a.b with both norms shrunk by this
#: relative amount, so that rounding (at most some 1e-15 of the norms) keeps each cost at
#: or below the true one.
REDUCED_SHRINK = 1e-12


@dataclass(frozen=True)
class NeighbourData:
    """Stacked frames and bound data of a fragment set (`prepare_neighbours`)."""

    X: np.ndarray  # (sum T, D) centred frames
    sq: np.ndarray  # (sum T,) their squared norms
    Z: np.ndarray  # (sum T, d) principal coordinates kept for the bounds
    sqz: np.ndarray  # (sum T,) their squared norms, shrunk by REDUCED_SHRINK
    offsets: np.ndarray  # (N + 1,)
    lengths: np.ndarray  # (N,)
    lo: np.ndarray  # (N, S, d) segment boxes
    hi: np.ndarray
    glo: np.ndarray  # (N, d) whole-fragment boxes
    ghi: np.ndarray
    count: np.ndarray  # (N, S) middle frames (rows 1 .. T - 2) in each segment
    ends: np.ndarray  # (N, 2, d) principal coordinates of the first and the last frame
    summary: np.ndarray  # (N, SUMMARY_FRAMES d)
    summary_sq: np.ndarray  # (N,)
    mean: np.ndarray  # (D,) the mean taken out of the frames (queries are centred by it)
    axes: np.ndarray | None  # (D, d) the principal axes of Z, None when Z is X

    @property
    def n(self) -> int:
        return int(self.lengths.shape[0])


@njit(cache=True, nogil=True)
def _sqdist(XA, a, XB, b):  # pragma: no cover - compiled
    s = 0.0
    for d in range(XA.shape[1]):
        v = XA[a, d] - XB[b, d]
        s += v * v
    return s


@njit(cache=True, nogil=True)
def _ends(XA, oi, Ti, XB, oj, Tj):  # pragma: no cover - compiled
    """Costs of the path's first and last cells (one cell when both have one frame)."""
    s = _sqdist(XA, oi, XB, oj)
    if Ti > 1 or Tj > 1:
        s += _sqdist(XA, oi + Ti - 1, XB, oj + Tj - 1)
    return s


@njit(cache=True, nogil=True)
def _reduced_ends(EA, i, Ti, EB, j, Tj):  # pragma: no cover - compiled
    """A lower bound of `_ends` from the first and last frames' principal coordinates
    (``E`` is small enough to stay in cache, unlike the frames)."""
    s = 0.0
    for d in range(EA.shape[2]):
        v = EA[i, 0, d] - EB[j, 0, d]
        s += v * v
    if Ti > 1 or Tj > 1:
        for d in range(EA.shape[2]):
            v = EA[i, 1, d] - EB[j, 1, d]
            s += v * v
    return s


@njit(cache=True, nogil=True)
def _gap(alo, ahi, blo, bhi):  # pragma: no cover - compiled
    """Squared distance between two boxes."""
    s = 0.0
    for d in range(alo.shape[0]):  # branch-free, so the loop vectorises
        u = max(blo[d] - ahi[d], alo[d] - bhi[d], 0.0)
        s += u * u
    return s


@njit(cache=True, nogil=True)
def _box_bounds(loA, hiA, gloA, ghiA, countA, i, loB, hiB, gloB, ghiB, countB, j, ends, thr,
                G):  # pragma: no cover - compiled
    """Box lower bounds of the raw SSD of i (of side A) and j (of side B); ``inf`` as soon
    as one exceeds ``thr``.

    First each segment box against the other fragment's whole box, then segment against
    segment (``G`` (S, S) scratch), both directions; else returns the largest bound.
    """
    S = loA.shape[1]
    a = ends
    b = ends
    for s in range(S):
        a += countA[i, s] * _gap(loA[i, s], hiA[i, s], gloB[j], ghiB[j])
        b += countB[j, s] * _gap(loB[j, s], hiB[j, s], gloA[i], ghiA[i])
    if a > thr or b > thr:
        return np.inf
    for s in range(S):
        for g in range(S):
            G[s, g] = _gap(loA[i, s], hiA[i, s], loB[j, g], hiB[j, g])
    a = ends
    b = ends
    for s in range(S):
        ma = G[s, 0]
        mb = G[0, s]
        for g in range(1, S):
            if G[s, g] < ma:
                ma = G[s, g]
            if G[g, s] < mb:
                mb = G[g, s]
        a += countA[i, s] * ma
        b += countB[j, s] * mb
    if a > thr or b > thr:
        return np.inf
    return a if a > b else b


@njit(cache=True, nogil=True)
def _frame_bound(Z, oi, Ti, lo, hi, j, ends, thr, terms):  # pragma: no cover - compiled
    """``ends`` plus, for each middle frame p of i, its squared distance ``terms[p]`` to the
    nearest segment box of j; stops once the sum exceeds ``thr``."""
    s = ends
    S = lo.shape[1]
    for p in range(1, Ti - 1):
        best = np.inf
        for g in range(S):
            b = 0.0
            for d in range(Z.shape[1]):  # branch-free, so the loop vectorises
                v = Z[oi + p, d]
                u = max(lo[j, g, d] - v, v - hi[j, g, d], 0.0)
                b += u * u
            if b < best:
                best = b
        terms[p] = best
        s += best
        if s > thr:
            return s
    return s


@njit(cache=True, nogil=True)
def _suffix(terms, Ti, last, suf):  # pragma: no cover - compiled
    """``suf[p]``: a lower bound of the cost a path adds below row p: the middle rows'
    ``terms`` and ``last``, the cost of the final cell."""
    acc = 0.0
    suf[Ti - 1] = 0.0
    for p in range(Ti - 2, -1, -1):
        acc += last if p == Ti - 2 else terms[p + 1]
        suf[p] = acc


@njit(cache=True, nogil=True)
def _row_min(r):  # pragma: no cover - compiled
    m = r[0]
    for q in range(1, r.shape[0]):
        if r[q] < m:
            m = r[q]
    return m


@njit(cache=True, nogil=True)
def _pair_abandon(XA, sqA, oi, Ti, XB, sqB, oj, Tj, B, thr, suf,
                  done):  # pragma: no cover - compiled
    """Raw SSD of XA[oi:oi+Ti] against XB[oj:oj+Tj], or inf once a row minimum plus ``suf``
    of that row exceeds thr (checked every four rows).

    ``sq`` are the rows' squared norms: the exact DP runs it on the frames, the reduced DP
    on their principal coordinates with the norms shrunk by ``REDUCED_SHRINK``. Five
    rolling rows in ``B`` (shape (5, >= Tj)); the products four rows at a time, and the
    recurrence four rows at once (``_four_rows``). ``done[0]`` gets the rows computed.
    """
    sy = sqB[oj : oj + Tj]
    r0 = B[0, :Tj]
    _gram_rows(XA, oi, 1, XB, oj, Tj, B)
    _first_row(r0, sqA[oi], sy)
    done[0] = 1
    if _row_min(r0) + suf[0] > thr:
        return np.inf
    p = 1
    while p < Ti:
        n = 4 if p + 4 <= Ti else 1
        _gram_rows(XA, oi + p, n, XB, oj, Tj, B[1:])
        if n == 4:
            _four_rows(r0, B[1, :Tj], B[2, :Tj], B[3, :Tj], B[4, :Tj],
                       sqA[oi + p], sqA[oi + p + 1], sqA[oi + p + 2], sqA[oi + p + 3], sy)
        else:
            _one_row(r0, B[1, :Tj], sqA[oi + p], sy)
        r0[:] = B[n, :Tj]
        p += n
        done[0] = p
        if _row_min(r0) + suf[p - 1] > thr:
            return np.inf
    return r0[Tj - 1]


@njit(cache=True, nogil=True)
def _insert(bv, bi, v, j):  # pragma: no cover - compiled
    """Put (v, j) into the sorted K best when it precedes the last (ties by index)."""
    k = bv.shape[0]
    if not (v < bv[k - 1] or (v == bv[k - 1] and j < bi[k - 1])):
        return
    pos = k - 1
    while pos > 0 and (bv[pos - 1] > v or (bv[pos - 1] == v and bi[pos - 1] > j)):
        bv[pos] = bv[pos - 1]
        bi[pos] = bi[pos - 1]
        pos -= 1
    bv[pos] = v
    bi[pos] = j


@njit(cache=True, nogil=True)
def _visit(A, B, i, j, normalise, bv, bi, buf, G, terms, suf, st):  # pragma: no cover - compiled
    """Run the bound cascade and, if needed, the exact DP of candidate j (of side B) for
    query i (of side A); a side is the tuple of `_side_arrays`."""
    XA, sqA, ZA, sqzA, offA, lenA, loA, hiA, gloA, ghiA, countA, EA = A
    XB, sqB, ZB, sqzB, offB, lenB, loB, hiB, gloB, ghiB, countB, EB = B
    oi, Ti = offA[i], lenA[i]
    oj, Tj = offB[j], lenB[j]
    f = 2.0 / (Ti + Tj) if normalise else 1.0
    k = bv.shape[0]
    kth = bv[k - 1]
    st[0] += 1
    # a candidate only enters with (value, index) below the K-th: raw <= kth / f,
    # widened so rounding never prunes an entrant
    thr = kth / f * (1.0 + 1e-12) if kth < np.inf else np.inf
    if thr < np.inf:
        bthr = thr * (1.0 + BOUND_SLACK)
        # the end cells' cost on the principal coordinates for the box bounds (most
        # candidates stop there); on the frames themselves from the frame bound on
        if _box_bounds(loA, hiA, gloA, ghiA, countA, i, loB, hiB, gloB, ghiB, countB, j,
                       _reduced_ends(EA, i, Ti, EB, j, Tj), bthr, G) > bthr:
            st[1] += 1
            return
        ends = _ends(XA, oi, Ti, XB, oj, Tj)
        if (_frame_bound(ZB, oj, Tj, loA, hiA, i, ends, bthr, terms) > bthr
                or _frame_bound(ZA, oi, Ti, loB, hiB, j, ends, bthr, terms) > bthr):
            st[2] += 1
            return
        # rows of i below each row: their frames' box distances, the last cell's cost
        last = _sqdist(XA, oi + Ti - 1, XB, oj + Tj - 1) if Ti > 1 else 0.0
        _suffix(terms, Ti, last, suf)
        st[3] += 1
        done = np.zeros(1, dtype=np.int64)
        if _pair_abandon(ZA, sqzA, oi, Ti, ZB, sqzB, oj, Tj, buf, bthr, suf, done) > bthr:
            st[4] += 1
            return
    else:  # no bound below the rows yet
        suf[:Ti] = 0.0
    st[5] += 1
    done = np.zeros(1, dtype=np.int64)
    raw = _pair_abandon(XA, sqA, oi, Ti, XB, sqB, oj, Tj, buf, thr, suf, done)
    st[7] += done[0] * Tj
    if raw == np.inf:
        st[6] += 1
        return
    _insert(bv, bi, raw * f, j)


@njit(cache=True, nogil=True)
def _longest(lengths):  # pragma: no cover - compiled
    tmax = 0
    for t in range(lengths.shape[0]):
        if lengths[t] > tmax:
            tmax = lengths[t]
    return tmax


@njit(parallel=True, cache=True)
def _knn_rows(A, B, queries, first, k, normalise, own, out_idx, out_val,
              stats):  # pragma: no cover - compiled
    """K nearest fragments of side B to each query (a fragment of side A): candidates
    ``first[r]`` in order, then the rest in index order; with ``own`` (A is B) a query is
    not its own candidate. ``out_idx[r], out_val[r]`` sorted by (SSD, index); ``stats[r]``
    the counters of `STAT_COLUMNS`."""
    N = B[5].shape[0]
    ta = _longest(A[5])
    tb = _longest(B[5])
    S = A[6].shape[1]
    for r in prange(queries.shape[0]):
        i = queries[r]
        buf = np.empty((5, tb))
        G = np.empty((S, S))
        terms = np.zeros(max(ta, tb))
        suf = np.zeros(ta)
        bv = np.full(k, np.inf)
        bi = np.full(k, -1, dtype=np.int64)
        seen = np.zeros(N, dtype=np.bool_)
        if own:
            seen[i] = True
        st = np.zeros(stats.shape[1], dtype=np.int64)
        for c in range(first.shape[1]):
            j = first[r, c]
            if seen[j]:
                continue
            seen[j] = True
            _visit(A, B, i, j, normalise, bv, bi, buf, G, terms, suf, st)
        for j in range(N):
            if not seen[j]:
                _visit(A, B, i, j, normalise, bv, bi, buf, G, terms, suf, st)
        out_idx[r] = bi
        out_val[r] = bv
        stats[r] = st


def _axes(X: np.ndarray, dims: int) -> np.ndarray | None:
    """The first ``dims`` principal axes of X (centred), (D, dims), estimated from every
    8th frame (any orthonormal axes keep the bounds exact); None when X has at most
    ``dims`` columns (the frames are their own coordinates)."""
    if dims >= X.shape[1]:
        return None
    S = X[::8]
    _, V = np.linalg.eigh(S.T @ S)
    return np.ascontiguousarray(V[:, ::-1][:, :dims])


def _boxes(Z: np.ndarray, offsets, lengths, segments: int):
    """Per fragment: segment boxes, whole box and middle-frame count of each segment."""
    N, d = lengths.shape[0], Z.shape[1]
    lo, hi = np.empty((N, segments, d)), np.empty((N, segments, d))
    count = np.zeros((N, segments))
    for n in range(N):
        T = int(lengths[n])
        F = Z[offsets[n] : offsets[n] + T]
        edges = np.linspace(0, T, segments + 1).round().astype(np.int64)
        for g in range(segments):
            a = min(int(edges[g]), T - 1)
            b = max(int(edges[g + 1]), a + 1)
            lo[n, g], hi[n, g] = F[a:b].min(axis=0), F[a:b].max(axis=0)
            count[n, g] = max(0, min(b, T - 1) - max(a, 1)) if b > a else 0
    return lo, hi, lo.min(axis=1), hi.max(axis=1), count


def _with_bounds(X, sq, offsets, lengths, mean, axes) -> NeighbourData:
    """The bound data of centred frames ``X`` on ``axes`` (see `_axes`)."""
    Z = np.ascontiguousarray(X) if axes is None else np.ascontiguousarray(X @ axes)
    lo, hi, glo, ghi, count = _boxes(Z, offsets, lengths, BOX_SEGMENTS)
    summ = summaries([Z[offsets[n] : offsets[n + 1]] for n in range(len(lengths))],
                     SUMMARY_FRAMES)
    ends = np.ascontiguousarray(np.stack([Z[offsets[:-1]], Z[offsets[1:] - 1]], axis=1))
    sqz = np.einsum("ij,ij->i", Z, Z) * (1.0 - REDUCED_SHRINK)
    return NeighbourData(X, sq, Z, sqz, offsets, lengths, lo, hi, glo, ghi, count, ends, summ,
                         np.einsum("ij,ij->i", summ, summ), mean, axes)


def prepare_neighbours(seqs: Sequence) -> NeighbourData:
    """Stacked frames and bound data of ``seqs`` for `ssd_neighbours` (validated as there)."""
    arrays = _as_sequences(seqs, at_least=2)
    lengths, offsets, X, sq, mean = _stacked(arrays)
    return _with_bounds(X, sq, offsets, lengths, mean, _axes(X, REDUCED_DIMS))


def prepare_queries(data: NeighbourData, seqs: Sequence) -> NeighbourData:
    """Bound data of query sequences ``seqs`` on ``data``'s centre and principal axes, for
    `nearest_fragments`.

    Raises `ShapeError` as ``ssd_matrix`` does for bad sequences, and when their width is
    not the database's.
    """
    arrays = _as_sequences(seqs, at_least=1)
    if arrays[0].shape[1] != data.X.shape[1]:
        raise ShapeError(
            f"queries have {arrays[0].shape[1]} columns but the fragments have {data.X.shape[1]}"
        )
    lengths, offsets, X, sq, _ = _stacked(arrays, data.mean)
    return _with_bounds(X, sq, offsets, lengths, data.mean, data.axes)


def _side_arrays(data: NeighbourData) -> tuple:
    """The arrays `_visit` reads of one side, in its order."""
    return (data.X, data.sq, data.Z, data.sqz, data.offsets, data.lengths, data.lo, data.hi,
            data.glo, data.ghi, data.count, data.ends)


def _first_candidates(queries: NeighbourData, q: np.ndarray, data: NeighbourData,
                      m: int) -> np.ndarray:
    """The ``m`` fragments of ``data`` nearest each query ``q`` of ``queries`` by summary,
    nearest first, (Q, m)."""
    S = data.summary
    cheap = (queries.summary_sq[q, None] + data.summary_sq[None, :]
             - 2.0 * (queries.summary[q] @ S.T))
    if m < cheap.shape[1]:
        part = np.argpartition(cheap, m - 1, axis=1)[:, :m]
    else:
        part = np.broadcast_to(np.arange(cheap.shape[1]), cheap.shape)
    near = np.take_along_axis(cheap, part, axis=1)
    return np.ascontiguousarray(
        np.take_along_axis(part, np.argsort(near, axis=1, kind="stable"), axis=1)
    ).astype(np.int64)


def _search(queries: NeighbourData, rows: np.ndarray, data: NeighbourData, k: int,
            normalise: bool, progress, own: bool):
    """`_knn_rows` over ``rows`` of ``queries`` in chunks of `QUERY_CHUNK`: idx, dist, stats."""
    R = rows.size
    idx = np.empty((R, k), dtype=np.int64)
    dist = np.empty((R, k))
    stats = np.zeros((R, len(STAT_COLUMNS)), dtype=np.int64)
    m = min(data.n, max(FIRST, 2 * k + 1))
    A, B = _side_arrays(queries), _side_arrays(data)
    with _single_threaded_blas():
        for a in range(0, R, QUERY_CHUNK):
            b = min(a + QUERY_CHUNK, R)
            q = rows[a:b]
            _knn_rows(A, B, q, _first_candidates(queries, q, data, m), k, normalise, own,
                      idx[a:b], dist[a:b], stats[a:b])
            if progress is not None:
                progress(b, R)
    return idx, dist, stats


def ssd_neighbours(
    seqs: Sequence | NeighbourData,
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
    seqs : sequence of array_like, each shape (T_n, D), or NeighbourData
        The fragments (as for ``ssd_matrix``), or their `prepare_neighbours`.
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
        Also return an (R, len(STAT_COLUMNS)) int64 array of per-row counters.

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
    data = seqs if isinstance(seqs, NeighbourData) else prepare_neighbours(seqs)
    N = data.n
    if int(k) != k or not 1 <= k <= N - 1:
        raise ShapeError(f"k must be an integer in [1, {N - 1}], got {k!r}")
    k = int(k)
    queries = np.arange(N, dtype=np.int64) if rows is None else np.asarray(rows, dtype=np.int64)
    if queries.ndim != 1 or (queries.size and (queries.min() < 0 or queries.max() >= N)):
        raise ShapeError(f"rows must be fragment indices in [0, {N - 1}]")
    idx, dist, stats = _search(data, queries, data, k, normalise, progress, own=True)
    if return_stats:
        return idx, dist, stats
    return idx, dist


def nearest_fragments(
    data: NeighbourData,
    seqs: Sequence | NeighbourData,
    k: int,
    *,
    normalise: bool = True,
    return_stats: bool = False,
):
    """Exact ``k`` nearest fragments of ``data`` by SSD to each of some other sequences.

    The same search as `ssd_neighbours`, for queries that are not fragments of ``data``
    (e.g. the snippets of an input being segmented), with the same bounds on ``data``'s
    principal axes.

    Parameters
    ----------
    data : NeighbourData
        The fragments (`prepare_neighbours`).
    seqs : sequence of array_like, each shape (T_q, D), or NeighbourData
        The queries, or their `prepare_queries` on ``data``.
    k : int
        Fragments per query, 1 <= k <= N.
    normalise, return_stats : bool
        As in `ssd_neighbours`; ``normalise=False`` ranks by the raw SSD, the cost the
        segmentation adds for a snippet matched to a fragment (paper eq. 8).

    Returns
    -------
    idx, dist : numpy.ndarray, shape (Q, k)
        Fragment indices of each query, nearest first, ties by index, and their SSDs.

    Raises
    ------
    ShapeError
        As `prepare_queries`; also for k out of range.
    """
    queries = seqs if isinstance(seqs, NeighbourData) else prepare_queries(data, seqs)
    if int(k) != k or not 1 <= k <= data.n:
        raise ShapeError(f"k must be an integer in [1, {data.n}], got {k!r}")
    idx, dist, stats = _search(queries, np.arange(queries.n, dtype=np.int64), data, int(k),
                               normalise, None, own=False)
    if return_stats:
        return idx, dist, stats
    return idx, dist
