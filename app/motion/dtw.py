"""Content matching by dynamic time warping: the SSD of paper eq. 3-5.

``SSD(X_i, X_j) = min_w sum_n d(w(n))`` with the local cost
``d(p, q) = ||X_i(p) - X_j(q)||^2`` (eq. 3), over warping paths that start at the first
frames and end at the last frames of both fragments (eq. 4) and move by exactly one of the
three steps ``(p-1, q)``, ``(p-1, q-1)``, ``(p, q-1)`` (eq. 5). No window, no slope
constraint, no step weights.

Public functions
----------------
``local_costs(X, Y)``
    The (Ti, Tj) matrix of squared Euclidean frame distances.
``ssd(X, Y, *, normalise=True)``
    The SSD value only.
``ssd_path(X, Y, *, normalise=True)``
    The SSD value and the optimal path, an (L, 2) int64 array of 0-based frame pairs.
``ssd_matrix(seqs, *, normalise=True, progress=None)``
    The symmetric (N, N) SSD matrix of N fragments, parallel over blocks of pairs.

Normalisation
-------------
The raw eq. 3 sum grows with the fragment lengths, so a single "similar content"
threshold would favour short fragments. With ``normalise=True`` (the default everywhere)
the raw sum is divided by the mean fragment length ``(T_i + T_j) / 2``::

    SSD_norm = SSD * 2 / (T_i + T_j)

The divisor depends only on the pair, never on the path, so the minimising path is exactly
the eq. 3 path and ``SSD_norm`` is still a minimum over eq. 4-5 paths. It reads as a mean
squared pose difference per frame: for two equally long fragments aligned frame by frame it
is exactly the mean of ``d(p, p)``, and every optimal path has between ``max(T_i, T_j)`` and
``T_i + T_j - 1`` cells, so it stays within a factor of two of the mean cost per path cell.
Pass ``normalise=False`` for the raw sum of eq. 3.

Joint weighting
---------------
Every column of the pose arrays weighs the same: ``d`` is the plain squared Euclidean
distance. Weighting joints (and leaving out root translation, whose absolute value says
nothing about content) is the job of the features passed in; ``pose.content_features``
builds those for content matching. Scale a column by ``sqrt(w)`` to give it weight ``w``.

Implementation
--------------
The local costs are a matrix product, ``||x||^2 + ||y||^2 - 2 x y^T``, after subtracting
the common mean of both fragments (the costs are translation invariant and the centring
keeps the cancellation error small), clipped at zero. The recurrence
``A(p, q) = d(p, q) + min(A(p-1, q), A(p-1, q-1), A(p, q-1))`` is latency bound along a row,
so the kernels advance four rows at once, skewed by one column, keeping four independent
chains in flight, and form each local cost from its product in the same pass.

``ssd`` and ``ssd_path`` (one pair) form the product with a 4 x 4 register-blocked numba
micro-kernel rather than a BLAS call: a multi-threaded BLAS on a shared 2-core machine was
measured up to 100x *slower* for fragment-sized products (its threads wait to be
scheduled), and limiting it to one thread costs 30-130 us per call. ``ssd_path`` keeps the
whole table for the backtrack.

``ssd_matrix`` runs on a small thread pool (``numba.get_num_threads()`` threads). Its
fragments are cut into runs of about ``BLOCK_FRAMES`` frames; each task forms the
products of two runs in one single-threaded BLAS call (numpy's ``matmul``, about 1.5x the
micro-kernel's rate and near the machine's matmul rate at these sizes), then runs the
recurrence of every pair of the two runs in a ``nogil`` numba kernel. BLAS is limited to
one thread for the call (``threadpoolctl``); numba's own ``np.dot`` is not used because a
kernel calling it cannot be cached.

Threading layer: numba's default priority tries TBB first, whose parallel regions cost
0.4-0.7 ms each on our machines against a few microseconds for OpenMP. Unless the
user chose a layer (``NUMBA_THREADING_LAYER`` or ``NUMBA_THREADING_LAYER_PRIORITY``), this
module sets ``numba.config.THREADING_LAYER_PRIORITY`` to omp, workqueue, tbb before the first
parallel call; numba then takes the first of those that loads (workqueue always does), so a
machine without OpenMP falls back gracefully. ``threading_layer()`` reports the layer in use.
Every kernel is compiled with ``cache=True``; the compiled code is stored next to this file
(``__pycache__``) and reused by later processes.
"""

from __future__ import annotations

import functools
import logging
import threading
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor

import numba
import numpy as np
from numba import njit, prange

from app.motion.errors import ShapeError
from app.motion.template_filter import summaries

__all__ = ["local_costs", "ssd", "ssd_path", "ssd_matrix", "ssd_neighbours", "threading_layer"]

logger = logging.getLogger(__name__)

#: Threading layers in the order we prefer them (see the module docstring).
PREFERRED_THREADING_LAYERS = ("omp", "workqueue", "tbb")
_NUMBA_DEFAULT_PRIORITY = ["tbb", "omp", "workqueue"]
#: ``ssd_matrix`` reports progress about this many times ...
PROGRESS_STEPS = 10
#: ... but at most once per this many pairs (and always when done).
PAIRS_PER_REGION_MIN = 256
#: ``ssd_matrix`` forms the local-cost products of runs of fragments of about this many
#: frames against each other, one BLAS call per pair of runs.
BLOCK_FRAMES = 512


def _prefer_fast_threading_layer() -> None:
    """Put OpenMP first in numba's layer priority unless the user configured one."""
    if str(numba.config.THREADING_LAYER).lower() != "default":
        return  # an explicit NUMBA_THREADING_LAYER wins
    if list(numba.config.THREADING_LAYER_PRIORITY) != _NUMBA_DEFAULT_PRIORITY:
        return  # an explicit NUMBA_THREADING_LAYER_PRIORITY wins
    numba.config.THREADING_LAYER_PRIORITY = list(PREFERRED_THREADING_LAYERS)


_prefer_fast_threading_layer()


def threading_layer() -> str:
    """Name of the numba threading layer in use ("omp", "workqueue" or "tbb").

    Launches numba's thread pool if no parallel kernel has run yet.
    """
    try:
        return numba.threading_layer()
    except ValueError:  # not launched yet: run a trivial parallel kernel once
        _touch_parallel(np.zeros(2))
        return numba.threading_layer()


@njit(parallel=True, cache=True)
def _touch_parallel(a):  # pragma: no cover - compiled
    for k in prange(a.shape[0]):
        a[k] = k
    return a


@functools.cache
def _blas_controller():
    """threadpoolctl's view of the loaded BLAS libraries (built once; it scans them)."""
    from threadpoolctl import ThreadpoolController

    return ThreadpoolController()


def _single_threaded_blas():
    """Context in which BLAS runs on the calling thread only.

    ``ssd_matrix`` calls BLAS from several threads at once; a multi-threaded BLAS there
    runs threads per call that fight each other (measured 25x slower on 2 cores).
    """
    return _blas_controller().limit(limits=1, user_api="blas")


# --------------------------------------------------------------------------- validation


def _as_sequence(X, name: str, *, check_finite: bool = True) -> np.ndarray:
    """Return ``X`` as a finite, C-contiguous float64 (T, D) array or raise ShapeError.

    With ``check_finite=False`` the caller promises to call ``_check_finite`` if its
    results are not finite (the single-pair functions check their row norms instead).
    """
    try:
        A = np.asarray(X, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"{name} must be a numeric (n_frames, n_dims) array: {exc}") from exc
    if A.ndim != 2:
        raise ShapeError(f"{name} must have shape (n_frames, n_dims), got {A.shape}")
    if A.shape[0] < 1 or A.shape[1] < 1:
        raise ShapeError(f"{name} must have at least one frame and one column, got {A.shape}")
    if check_finite:
        _check_finite(A, name)
    return np.ascontiguousarray(A)


def _check_finite(A: np.ndarray, name: str) -> None:
    if not np.isfinite(A).all():
        bad = np.argwhere(~np.isfinite(A))[0]
        raise ShapeError(f"{name} has a non-finite value at frame {bad[0]}, column {bad[1]}")


def _as_pair(X, Y) -> tuple[np.ndarray, np.ndarray]:
    """Both fragments as clean arrays; finiteness is checked later by ``_centred``."""
    X = _as_sequence(X, "X", check_finite=False)
    Y = _as_sequence(Y, "Y", check_finite=False)
    if X.shape[1] != Y.shape[1]:
        raise ShapeError(
            f"X and Y must have the same number of columns, got {X.shape[1]} and {Y.shape[1]}"
        )
    return X, Y


def _norm_factor(Ti: int, Tj: int, normalise: bool) -> float:
    return 2.0 / (Ti + Tj) if normalise else 1.0


# --------------------------------------------------------------------------- local costs


@njit(cache=True, nogil=True)
def _centre_pair(X, Y, Xc, Yc, sx, sy):  # pragma: no cover - compiled
    """Write X and Y minus their common mean into Xc, Yc and the squared row norms into sx, sy."""
    Ti, D = X.shape
    Tj = Y.shape[0]
    mean = np.zeros(D)
    for p in range(Ti):
        for d in range(D):
            mean[d] += X[p, d]
    for q in range(Tj):
        for d in range(D):
            mean[d] += Y[q, d]
    mean /= Ti + Tj
    for p in range(Ti):
        s = 0.0
        for d in range(D):
            v = X[p, d] - mean[d]
            Xc[p, d] = v
            s += v * v
        sx[p] = s
    for q in range(Tj):
        s = 0.0
        for d in range(D):
            v = Y[q, d] - mean[d]
            Yc[q, d] = v
            s += v * v
        sy[q] = s


def _centred(X: np.ndarray, Y: np.ndarray):
    """Both fragments minus their common mean, and their squared row norms.

    Raises ShapeError for non-finite input: a NaN or infinity anywhere makes the norms
    non-finite, and only then are the inputs searched for the culprit.
    """
    Xc = np.empty_like(X)
    Yc = np.empty_like(Y)
    sx = np.empty(X.shape[0])
    sy = np.empty(Y.shape[0])
    _centre_pair(X, Y, Xc, Yc, sx, sy)
    if not np.isfinite(sx.sum() + sy.sum()):
        _check_finite(X, "X")
        _check_finite(Y, "Y")
        raise ShapeError("X and Y hold values too large to square (|x| > 1e150)")
    return Xc, Yc, sx, sy


def local_costs(X, Y) -> np.ndarray:
    """Local cost matrix ``d(p, q) = ||X(p) - Y(q)||^2`` of eq. 3.

    Parameters
    ----------
    X : array_like, shape (Ti, D)
        First fragment, one pose vector per frame.
    Y : array_like, shape (Tj, D)
        Second fragment, same columns as ``X``.

    Returns
    -------
    numpy.ndarray, shape (Ti, Tj), float64
        Squared Euclidean distances, computed as ``||x||^2 + ||y||^2 - 2 x y^T`` with one
        matrix product after centring both fragments on their common mean, clipped at 0.

    Raises
    ------
    ShapeError
        If either input is not a finite 2-D array or the widths differ.

    Examples
    --------
    >>> local_costs([[0.0, 0.0], [1.0, 1.0]], [[1.0, 0.0]]).tolist()
    [[1.0], [1.0]]
    """
    X, Y = _as_pair(X, Y)
    Xc, Yc, sx, sy = _centred(X, Y)
    G = np.empty((X.shape[0], Y.shape[0]))
    _gram_rows(Xc, 0, X.shape[0], Yc, 0, Y.shape[0], G)
    _costs_all(G, sx, sy)
    return G


# --------------------------------------------------------------------------- kernels
#
# The recurrence A(p, q) = d(p, q) + min(A(p-1, q), A(p-1, q-1), A(p, q-1)) is latency
# bound along a row (each cell waits for its left neighbour). The kernels therefore advance
# four rows at once, skewed by one column each, so four independent chains are in flight;
# rows are 1-D contiguous views (2-D slicing inside the loops defeats vectorisation).


@njit(cache=True, nogil=True)
def _costs_row(g, s, sy, out):  # pragma: no cover - compiled
    """out[q] = max(s + sy[q] - 2 g[q], 0); ``out`` may be ``g``."""
    for q in range(g.shape[0]):
        c = s + sy[q] - 2.0 * g[q]
        out[q] = c if c > 0.0 else 0.0


@njit(cache=True, nogil=True)
def _costs_all(G, sx, sy):  # pragma: no cover - compiled
    """``_costs_row`` on every row of G, in place."""
    for p in range(G.shape[0]):
        _costs_row(G[p], sx[p], sy, G[p])


@njit(cache=True, nogil=True)
def _first_row(g, s, sy):  # pragma: no cover - compiled
    """Row 0 of A from its products ``g`` (in place): only steps in q are possible (eq. 4-5)."""
    acc = 0.0
    for q in range(g.shape[0]):
        c = s + sy[q] - 2.0 * g[q]
        acc += c if c > 0.0 else 0.0
        g[q] = acc


@njit(cache=True, nogil=True)
def _one_row(prev, g, s, sy):  # pragma: no cover - compiled
    """Turn the products in ``g`` (row norm ``s``) into A given the finished row ``prev``."""
    c = s + sy[0] - 2.0 * g[0]
    left = (c if c > 0.0 else 0.0) + prev[0]
    g[0] = left
    for q in range(1, g.shape[0]):
        c = s + sy[q] - 2.0 * g[q]
        c = c if c > 0.0 else 0.0
        a = prev[q]
        b = prev[q - 1]
        m = a if a < b else b
        m = m if m < left else left
        left = m + c
        g[q] = left


@njit(cache=True, nogil=True)
def _four_rows(r0, r1, r2, r3, r4, s1, s2, s3, s4, sy):  # pragma: no cover - compiled
    """Like ``_one_row`` for rows r1..r4 (products, row norms s1..s4) below the finished r0.

    Row ``k`` works on column ``step - k + 1``, so the four left-neighbour chains are
    independent within one step; each row's left neighbour stays in a register and the
    local cost is formed from the product in the same pass (measured 1.45x faster than a
    separate cost pass). Written out by hand: a branch-free steady-state loop with every
    neighbour in registers measured no faster.
    """
    Tj = r0.shape[0]
    c = s1 + sy[0] - 2.0 * r1[0]
    l1 = (c if c > 0.0 else 0.0) + r0[0]
    r1[0] = l1
    c = s2 + sy[0] - 2.0 * r2[0]
    l2 = (c if c > 0.0 else 0.0) + l1
    r2[0] = l2
    c = s3 + sy[0] - 2.0 * r3[0]
    l3 = (c if c > 0.0 else 0.0) + l2
    r3[0] = l3
    c = s4 + sy[0] - 2.0 * r4[0]
    l4 = (c if c > 0.0 else 0.0) + l3
    r4[0] = l4
    for step in range(1, Tj + 3):
        q = step
        if q < Tj:
            c = s1 + sy[q] - 2.0 * r1[q]
            c = c if c > 0.0 else 0.0
            a = r0[q]
            b = r0[q - 1]
            m = a if a < b else b
            m = m if m < l1 else l1
            l1 = m + c
            r1[q] = l1
        q = step - 1
        if q >= 1 and q < Tj:
            c = s2 + sy[q] - 2.0 * r2[q]
            c = c if c > 0.0 else 0.0
            a = r1[q]
            b = r1[q - 1]
            m = a if a < b else b
            m = m if m < l2 else l2
            l2 = m + c
            r2[q] = l2
        q = step - 2
        if q >= 1 and q < Tj:
            c = s3 + sy[q] - 2.0 * r3[q]
            c = c if c > 0.0 else 0.0
            a = r2[q]
            b = r2[q - 1]
            m = a if a < b else b
            m = m if m < l3 else l3
            l3 = m + c
            r3[q] = l3
        q = step - 3
        if q >= 1 and q < Tj:
            c = s4 + sy[q] - 2.0 * r4[q]
            c = c if c > 0.0 else 0.0
            a = r3[q]
            b = r3[q - 1]
            m = a if a < b else b
            m = m if m < l4 else l4
            l4 = m + c
            r4[q] = l4


@njit(cache=True, nogil=True)
def _accumulate_rows(G, p0, sx, sy):  # pragma: no cover - compiled
    """Rows p0.. of G (products on entry) into accumulated costs; row p0 - 1 is finished.

    Row ``p`` of G uses the squared norm ``sx[p]``; with ``p0 == 0`` row 0 is the first
    row of the table.
    """
    Ti = G.shape[0]
    p = p0
    if p == 0:
        _first_row(G[0], sx[0], sy)
        p = 1
    while p + 4 <= Ti:
        _four_rows(G[p - 1], G[p], G[p + 1], G[p + 2], G[p + 3],
                   sx[p], sx[p + 1], sx[p + 2], sx[p + 3], sy)
        p += 4
    while p < Ti:
        _one_row(G[p - 1], G[p], sx[p], sy)
        p += 1


@njit(cache=True, nogil=True)
def _accumulate_gram(G, sx, sy):  # pragma: no cover - compiled
    """Overwrite G (Ti, Tj) with the accumulated costs A of eq. 3-5; return A[-1, -1].

    On entry ``G[p, q]`` is the product of centred frames, so the local cost is
    ``d(p, q) = max(sx[p] + sy[q] - 2 G[p, q], 0)``; ``A(0, 0) = d(0, 0)`` and
    ``A(p, q) = d(p, q) + min(A(p-1, q), A(p-1, q-1), A(p, q-1))`` over existing cells.
    """
    _accumulate_rows(G, 0, sx, sy)
    return G[G.shape[0] - 1, G.shape[1] - 1]


@njit(cache=True, nogil=True)
def _backtrack(A):  # pragma: no cover - compiled
    """Optimal path through accumulated costs A, from (0, 0) to (Ti-1, Tj-1).

    On ties the diagonal step wins, then the step in p, then the step in q.
    """
    Ti, Tj = A.shape
    out = np.empty((Ti + Tj - 1, 2), dtype=np.int64)
    p = Ti - 1
    q = Tj - 1
    n = 0
    out[n, 0] = p
    out[n, 1] = q
    while p > 0 or q > 0:
        if p == 0:
            q -= 1
        elif q == 0:
            p -= 1
        else:
            diag = A[p - 1, q - 1]
            up = A[p - 1, q]
            left = A[p, q - 1]
            if diag <= up and diag <= left:
                p -= 1
                q -= 1
            elif up <= left:
                p -= 1
            else:
                q -= 1
        n += 1
        out[n, 0] = p
        out[n, 1] = q
    return out[: n + 1][::-1].copy()


@njit(cache=True, nogil=True, fastmath={"reassoc", "contract"})
def _gram_rows(X, xr, n, Y, yr, m, out):  # pragma: no cover - compiled
    """out[k, q] = X[xr + k] . Y[yr + q] for k < n, q < m.

    A 4 x 4 register-blocked micro-kernel (16 accumulators; the sums over the columns
    vectorise), then single rows and columns for the remainders. Single threaded, with no
    BLAS call, so it behaves the same on a loaded machine and inside a parallel region.
    """
    D = X.shape[1]
    k = 0
    while k + 4 <= n:
        x0 = X[xr + k]
        x1 = X[xr + k + 1]
        x2 = X[xr + k + 2]
        x3 = X[xr + k + 3]
        q = 0
        while q + 4 <= m:
            y0 = Y[yr + q]
            y1 = Y[yr + q + 1]
            y2 = Y[yr + q + 2]
            y3 = Y[yr + q + 3]
            s00 = s01 = s02 = s03 = 0.0
            s10 = s11 = s12 = s13 = 0.0
            s20 = s21 = s22 = s23 = 0.0
            s30 = s31 = s32 = s33 = 0.0
            for d in range(D):
                a0 = x0[d]
                a1 = x1[d]
                a2 = x2[d]
                a3 = x3[d]
                b0 = y0[d]
                b1 = y1[d]
                b2 = y2[d]
                b3 = y3[d]
                s00 += a0 * b0
                s01 += a0 * b1
                s02 += a0 * b2
                s03 += a0 * b3
                s10 += a1 * b0
                s11 += a1 * b1
                s12 += a1 * b2
                s13 += a1 * b3
                s20 += a2 * b0
                s21 += a2 * b1
                s22 += a2 * b2
                s23 += a2 * b3
                s30 += a3 * b0
                s31 += a3 * b1
                s32 += a3 * b2
                s33 += a3 * b3
            o = out[k]
            o[q] = s00
            o[q + 1] = s01
            o[q + 2] = s02
            o[q + 3] = s03
            o = out[k + 1]
            o[q] = s10
            o[q + 1] = s11
            o[q + 2] = s12
            o[q + 3] = s13
            o = out[k + 2]
            o[q] = s20
            o[q + 1] = s21
            o[q + 2] = s22
            o[q + 3] = s23
            o = out[k + 3]
            o[q] = s30
            o[q + 1] = s31
            o[q + 2] = s32
            o[q + 3] = s33
            q += 4
        while q < m:
            y0 = Y[yr + q]
            s00 = s10 = s20 = s30 = 0.0
            for d in range(D):
                b0 = y0[d]
                s00 += x0[d] * b0
                s10 += x1[d] * b0
                s20 += x2[d] * b0
                s30 += x3[d] * b0
            out[k, q] = s00
            out[k + 1, q] = s10
            out[k + 2, q] = s20
            out[k + 3, q] = s30
            q += 1
        k += 4
    while k < n:
        x0 = X[xr + k]
        o = out[k]
        for q in range(m):
            y0 = Y[yr + q]
            s00 = 0.0
            for d in range(D):
                s00 += x0[d] * y0[d]
            o[q] = s00
        k += 1


@njit(cache=True, nogil=True)
def _pair_table(Xc, Yc, sx, sy):  # pragma: no cover - compiled
    """Accumulated-cost table A (Ti, Tj) of two centred fragments; see ``_accumulate_gram``."""
    Ti = Xc.shape[0]
    Tj = Yc.shape[0]
    G = np.empty((Ti, Tj))
    _gram_rows(Xc, 0, Ti, Yc, 0, Tj, G)
    _accumulate_gram(G, sx, sy)
    return G


@njit(cache=True, nogil=True)
def _block_ssd(G, sq, offsets, lengths, r0, r1, c0, c1, out):  # pragma: no cover - compiled
    """Raw SSD of fragments r0..r1-1 against c0..c1-1 (only j > i) into ``out[i, j]``.

    ``G`` is the product of the frames of those row fragments with those of the column
    fragments (one BLAS call by the caller); each pair's sub-block is turned into its
    accumulated costs in place. ``sq`` holds the squared norms of all frames.
    """
    R = offsets[r0]
    C = offsets[c0]
    for i in range(r0, r1):
        oi = offsets[i]
        Ti = lengths[i]
        for j in range(max(c0, i + 1), c1):
            oj = offsets[j]
            Tj = lengths[j]
            sub = G[oi - R : oi - R + Ti, oj - C : oj - C + Tj]
            _accumulate_rows(sub, 0, sq[oi : oi + Ti], sq[oj : oj + Tj])
            out[i, j] = sub[Ti - 1, Tj - 1]


def _block_pairs(rows: tuple[int, int], cols: tuple[int, int]) -> int:
    """Pairs (i, j > i) of a block of ``_block_ssd``."""
    return sum(max(0, cols[1] - max(cols[0], i + 1)) for i in range(*rows))


def _fragment_blocks(lengths: np.ndarray, frames: int) -> list[tuple[int, int]]:
    """Runs of consecutive fragments of about ``frames`` frames in all (at least one each)."""
    blocks, start, acc = [], 0, 0
    for k, T in enumerate(lengths.tolist()):
        if acc and acc + T > frames:
            blocks.append((start, k))
            start, acc = k, 0
        acc += T
    blocks.append((start, len(lengths)))
    return blocks


# --------------------------------------------------------------------------- public API


def ssd(X, Y, *, normalise: bool = True) -> float:
    """SSD of eq. 3: minimum summed squared pose difference over eq. 4-5 warping paths.

    Parameters
    ----------
    X : array_like, shape (Ti, D)
        First fragment (pose or content-feature vectors, one row per frame).
    Y : array_like, shape (Tj, D)
        Second fragment, same columns.
    normalise : bool, default True
        Divide by the mean length ``(Ti + Tj) / 2`` (see the module docstring); False
        gives the raw sum of eq. 3.

    Returns
    -------
    float
        The SSD, in squared units of the columns (per frame when normalised).

    Raises
    ------
    ShapeError
        If either input is not a finite 2-D array or the widths differ.

    Examples
    --------
    >>> ssd([[0.0], [1.0], [2.0]], [[0.0], [2.0]], normalise=False)
    1.0
    """
    X, Y = _as_pair(X, Y)
    A = _pair_table(*_centred(X, Y))
    cost = float(A[-1, -1])
    return cost * _norm_factor(X.shape[0], Y.shape[0], normalise)


def ssd_path(X, Y, *, normalise: bool = True) -> tuple[float, np.ndarray]:
    """SSD of eq. 3 and the optimal warping path ``w* = (p*, q*)``.

    Parameters
    ----------
    X : array_like, shape (Ti, D)
        First fragment.
    Y : array_like, shape (Tj, D)
        Second fragment, same columns.
    normalise : bool, default True
        As in ``ssd``; the path does not depend on it.

    Returns
    -------
    cost : float
        The SSD (equal to ``ssd(X, Y, normalise=normalise)``).
    path : numpy.ndarray, shape (L, 2), int64
        0-based frame pairs ``(p, q)``: ``path[0] == (0, 0)``,
        ``path[-1] == (Ti - 1, Tj - 1)`` and every step is one of (1, 0), (1, 1), (0, 1).
        ``max(Ti, Tj) <= L <= Ti + Tj - 1``. On ties the diagonal step is preferred.

    Raises
    ------
    ShapeError
        If either input is not a finite 2-D array or the widths differ.

    Examples
    --------
    >>> cost, path = ssd_path([[0.0], [1.0], [2.0]], [[0.0], [2.0]], normalise=False)
    >>> cost, path.tolist()
    (1.0, [[0, 0], [1, 0], [2, 1]])
    """
    X, Y = _as_pair(X, Y)
    A = _pair_table(*_centred(X, Y))
    cost = float(A[-1, -1])
    path = _backtrack(A)
    return cost * _norm_factor(X.shape[0], Y.shape[0], normalise), path


def ssd_matrix(
    seqs: Sequence,
    *,
    normalise: bool = True,
    progress: Callable[[int, int], None] | None = None,
) -> np.ndarray:
    """All-pairs SSD matrix of a set of fragments, parallel over pairs.

    Parameters
    ----------
    seqs : sequence of array_like, each shape (T_k, D)
        The fragments; lengths may differ, widths must agree.
    normalise : bool, default True
        As in ``ssd``.
    progress : callable, optional
        Called as ``progress(done_pairs, total_pairs)`` after each block of pairs.

    Returns
    -------
    numpy.ndarray, shape (N, N), float64
        Symmetric, zero diagonal; ``out[i, j]`` equals ``ssd(seqs[i], seqs[j])`` up to
        floating-point rounding.

    Raises
    ------
    ShapeError
        If ``seqs`` is empty, a fragment is not a finite 2-D array, or widths differ.
    """
    arrays = [_as_sequence(s, f"seqs[{k}]") for k, s in enumerate(seqs)]
    N = len(arrays)
    if N == 0:
        raise ShapeError("seqs must contain at least one fragment")
    width = arrays[0].shape[1]
    for k, A in enumerate(arrays):
        if A.shape[1] != width:
            raise ShapeError(f"seqs[{k}] has {A.shape[1]} columns but seqs[0] has {width}")
    out = np.zeros((N, N))
    total = N * (N - 1) // 2
    if total == 0:
        return out
    lengths = np.array([A.shape[0] for A in arrays], dtype=np.int64)
    offsets = np.zeros(N + 1, dtype=np.int64)
    np.cumsum(lengths, out=offsets[1:])
    Xall = np.concatenate(arrays, axis=0)
    Xall -= Xall.mean(axis=0)
    sq = np.einsum("ij,ij->i", Xall, Xall)
    blocks = _fragment_blocks(lengths, BLOCK_FRAMES)
    tasks = [(a, b) for a in range(len(blocks)) for b in range(a, len(blocks))]
    pairs = [_block_pairs(blocks[a], blocks[b]) for a, b in tasks]

    scratch = threading.local()  # one product buffer per thread (no page faults per task)

    def run(task: tuple[int, int]) -> None:
        (r0, r1), (c0, c1) = blocks[task[0]], blocks[task[1]]
        rows = Xall[offsets[r0] : offsets[r1]]
        cols = Xall[offsets[c0] : offsets[c1]]
        size = rows.shape[0] * cols.shape[0]
        buf = getattr(scratch, "buf", None)
        if buf is None or buf.size < size:
            buf = scratch.buf = np.empty(size)
        G = buf[:size].reshape(rows.shape[0], cols.shape[0])
        np.matmul(rows, cols.T, out=G)
        _block_ssd(G, sq, offsets, lengths, r0, r1, c0, c1, out)

    n_threads = max(1, min(numba.get_num_threads(), len(tasks)))
    step = max(PAIRS_PER_REGION_MIN, -(-total // PROGRESS_STEPS))
    done, reported = 0, 0
    with _single_threaded_blas(), ThreadPoolExecutor(n_threads) as pool:
        for k, _ in enumerate(pool.map(run, tasks)):
            done += pairs[k]
            due = done - reported >= step or done == total
            if progress is not None and done > reported and due:
                progress(done, total)
                reported = done
    out = out + out.T
    if normalise:
        out *= 2.0 / (lengths[:, None] + lengths[None, :])
    return out


# --------------------------------------------------------------------------- nearest neighbours
#
# Exact K nearest neighbours by SSD without all pairs. For each query the candidates are
# visited in the order of a cheap distance between length-normalised summaries (only an
# order: exactness never depends on it). A candidate is skipped when a lower bound of its
# SSD already exceeds the current K-th best, else its DP runs four rows at a time and is
# abandoned as soon as a row's minimum exceeds that value: every warping path crosses every
# row, the costs are non-negative, and a row's minimum never falls below the minimum of the
# row above it, so the final SSD is at least every row minimum.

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
    arrays = [_as_sequence(s, f"seqs[{n}]") for n, s in enumerate(seqs)]
    N = len(arrays)
    if N < 2:
        raise ShapeError("seqs must contain at least two fragments")
    width = arrays[0].shape[1]
    for n, A in enumerate(arrays):
        if A.shape[1] != width:
            raise ShapeError(f"seqs[{n}] has {A.shape[1]} columns but seqs[0] has {width}")
    if int(k) != k or not 1 <= k <= N - 1:
        raise ShapeError(f"k must be an integer in [1, {N - 1}], got {k!r}")
    k = int(k)
    queries = np.arange(N, dtype=np.int64) if rows is None else np.asarray(rows, dtype=np.int64)
    if queries.ndim != 1 or (queries.size and (queries.min() < 0 or queries.max() >= N)):
        raise ShapeError(f"rows must be fragment indices in [0, {N - 1}]")
    lengths = np.array([A.shape[0] for A in arrays], dtype=np.int64)
    offsets = np.zeros(N + 1, dtype=np.int64)
    np.cumsum(lengths, out=offsets[1:])
    Xall = np.concatenate(arrays, axis=0)
    Xall -= Xall.mean(axis=0)
    sq = np.einsum("ij,ij->i", Xall, Xall)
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
