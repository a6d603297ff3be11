"""Connected-word segmentation of an input against database fragments (paper eq. 8-11).

Given an input sequence ``Y`` (T, D) and fragments ``X_j`` (T_j, D), find the
concatenation ``[X_1 .. X_N]`` of any number of fragments (repeats allowed) and the
segmentation of ``Y`` into consecutive snippets ``[Y_1 .. Y_N]`` minimising the summed
squared differences along a warping path ``w(n) = (p, q, i)`` (eq. 8) under

* inside a fragment the three DTW steps (eq. 10): ``(p-1, q)``, ``(p-1, q-1)``,
  ``(p, q-1)``;
* a fragment may start at input frame ``p`` (its frame 0) when any fragment ended at
  ``p - 1``, or it stays on its frame 0 from ``p - 1`` (eq. 9);
* the path starts at input frame 0 on frame 0 of some fragment and ends at input frame
  ``T - 1`` on the last frame of some fragment (eq. 11).

The algorithm is Ney's one-pass dynamic programme for connected-word recognition. It
sweeps the input frame by frame keeping, for every fragment frame, only the best
accumulated cost of a path ending there and the input frame where the current fragment
occurrence started; per input frame it keeps one best fragment-end record (cost, which
fragment, where that occurrence started). Backtracking walks these per-frame records
from the end, so working memory is O(T + ΣT_j) (plus one block of local costs, at most
about 16 MB); no T × ΣT_j table is ever built.

Local costs ``d(p, q) = ||Y_p - X_q||²`` are computed a block of input frames at a
time with one BLAS matrix product against the stacked fragments (expanding the square
after subtracting the fragments' common mean, clipped at zero).

Glossary: ``T`` input frames, ``D`` feature width, ``S = ΣT_j`` stacked fragment frames.
"""

from __future__ import annotations

import contextlib
import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numba as nb
import numpy as np

from app.motion.errors import MotionError, ShapeError

log = logging.getLogger(__name__)

__all__ = ["Snippet", "Segmentation", "segment", "DEFAULT_MIN_RATIO", "DEFAULT_MAX_RATIO"]

DEFAULT_MIN_RATIO = 0.5
DEFAULT_MAX_RATIO = 2.0
#: Local costs are computed in blocks of about this many float64 values (16 MB).
BLOCK_VALUES = 2**21
MIN_BLOCK_ROWS = 8
MAX_BLOCK_ROWS = 512


@dataclass(frozen=True)
class Snippet:
    """One input snippet ``Y_n = Y[input_start:input_end]`` matched to fragment ``X_n``.

    Attributes
    ----------
    input_start, input_end : int
        Input frame range, end exclusive.
    fragment : int
        Index of the matched fragment in the ``fragments`` sequence given to `segment`.
    cost : float
        Summed squared differences along this snippet's part of the warping path (the
        DTW cost of the snippet against the fragment), transition penalty excluded.
    """

    input_start: int
    input_end: int
    fragment: int
    cost: float

    @property
    def n_frames(self) -> int:
        return self.input_end - self.input_start


@dataclass(frozen=True)
class Segmentation:
    """Result of `segment`.

    Attributes
    ----------
    snippets : list of Snippet
        In input order; they tile ``[0, T)`` without gaps or overlaps.
    total_cost : float
        Objective of eq. 8 (sum of snippet costs) plus ``transition_penalty`` times the
        number of transitions (``len(snippets) - 1``).
    n_input_frames : int
        ``T``.
    """

    snippets: list[Snippet]
    total_cost: float
    n_input_frames: int
    transition_penalty: float = 0.0
    candidates: tuple[int, ...] = field(default=())

    @property
    def fragments(self) -> list[int]:
        """The matched concatenation ``[X_1 .. X_N]`` as fragment indices."""
        return [s.fragment for s in self.snippets]

    @property
    def boundaries(self) -> list[int]:
        """Input frames where snippets 2..N start."""
        return [s.input_start for s in self.snippets[1:]]

    @property
    def match_cost(self) -> float:
        """Sum of the snippet costs (eq. 8 without transition penalties)."""
        return float(sum(s.cost for s in self.snippets))


def segment(
    Y: np.ndarray,
    fragments: Sequence[np.ndarray],
    *,
    min_ratio: float | None = DEFAULT_MIN_RATIO,
    max_ratio: float | None = DEFAULT_MAX_RATIO,
    transition_penalty: float = 0.0,
    candidates: Sequence[int] | np.ndarray | None = None,
    block_rows: int | None = None,
    blas_threads: int | None = 1,
    precision: str = "float64",
) -> Segmentation:
    """Segment ``Y`` into snippets each matching one database fragment (eq. 8-11).

    Parameters
    ----------
    Y : ndarray, shape (T, D)
        Input features (e.g. `app.motion.pose.content_features` of the input), float.
    fragments : sequence of ndarray, each shape (T_j, D)
        Database fragment features in the same feature space, ``T_j >= 1``.
    min_ratio, max_ratio : float or None
        Allowed snippet length relative to the matched fragment's length:
        ``ceil(min_ratio * T_j) <= len(Y_n) <= floor(max_ratio * T_j)`` (at least 1).
        ``None`` disables the bound. Trade-off: the pure eq. 8-11 problem (both ``None``)
        lets a fragment swallow a single input frame (vertical steps) or stretch over
        a long stretch, which over- or under-segments noisy input; bounds keep snippets
        plausible. With bounds active the one-pass programme is a heuristic: each DP
        cell keeps only its cheapest predecessor that does not exceed the maximum
        length, and the minimum is checked when the fragment ends, so a feasible
        segmentation slightly cheaper than the returned one can be missed. Without
        bounds the result is the exact global optimum.
    transition_penalty : float
        Cost added for every fragment-to-fragment transition (``>= 0``). Trade-off:
        larger values prefer fewer, longer snippets (fewer joins to blend later) at the
        price of a worse content match; 0 is the paper's objective.
    candidates : sequence of int, optional
        Indices of the fragments to match against, e.g. cluster medoids
        (`app.motion.clustering.medoids`). Default: every fragment. Trade-off: the DP
        cost is linear in the number of candidate frames, so matching against ``K``
        representatives of ``J`` fragments is about ``J / K`` times faster, but each
        snippet is matched to its cluster representative rather than the closest
        individual fragment (the piecewise synthesis then searches that cluster's
        content-neighbours anyway).
    block_rows : int, optional
        Input frames per block of local costs (memory ``block_rows * ΣT_j`` floats).
        Default: about ``BLOCK_VALUES / ΣT_j`` (16 MB), between 8 and 512 rows, so the
        block memory stays bounded while the number of BLAS calls stays small.
    blas_threads : int or None
        BLAS threads for the local-cost products (threadpoolctl). Default 1: the DP
        itself is serial, and on a shared or oversubscribed machine (several workers,
        other jobs) multi-threaded BLAS on these short products spends most of its time
        waiting for its threads (measured 3-5x slower under load). ``None`` leaves the
        BLAS default, which is faster on an idle multi-core machine for very large
        databases.
    precision : {"float64", "float32"}
        Floating type of the frame products behind the local costs. ``"float32"`` halves
        the product time and the block memory (after centring, the cost error is about
        1e-7 of the features' squared magnitude), but near-ties between paths may then
        resolve differently than in float64; accumulation is float64 either way.

    Returns
    -------
    Segmentation
        Snippets in input order with fragment indices into ``fragments``.

    Raises
    ------
    ShapeError
        If ``Y`` or a fragment is not a finite 2-D array, the widths differ, a fragment
        is empty, or the options are out of range.
    MotionError
        If no segmentation satisfies the length bounds.
    """
    Yc, cand, frags = _check_arrays(Y, fragments, candidates)
    _check_options(transition_penalty, min_ratio, max_ratio, block_rows, precision, blas_threads)
    T = Yc.shape[0]
    lens = np.array([X.shape[0] for X in frags], dtype=np.int64)
    min_len, max_len = _length_bounds(lens, T, min_ratio, max_ratio)
    end_cost, end_frag, end_start, S = _sweep(
        Yc, frags, lens, min_len, max_len, float(transition_penalty), block_rows,
        blas_threads, precision,
    )  # fmt: skip
    if not math.isfinite(end_cost[T - 1]):
        raise MotionError(
            f"no segmentation of {T} input frames satisfies the snippet length bounds "
            f"(min_ratio={min_ratio}, max_ratio={max_ratio}, fragment lengths "
            f"{int(lens.min())}..{int(lens.max())})"
        )
    snippets = _backtrack(end_cost, end_frag, end_start, cand, transition_penalty)
    total = float(end_cost[T - 1])
    log.debug("segmented %d frames against %d fragments (%d frames): %d snippets, cost %.4g",
              T, len(frags), S, len(snippets), total)
    return Segmentation(
        snippets=snippets,
        total_cost=total,
        n_input_frames=T,
        transition_penalty=float(transition_penalty),
        candidates=tuple(int(c) for c in cand),
    )


def _check_arrays(Y, fragments, candidates) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """The input, the candidate indices (sorted, unique) and their fragments, checked.

    Every array is a finite float64 (n, D) array of one width; ``Y`` and every candidate
    fragment have at least one frame.
    """
    Yc = _as_2d("Y", Y)
    T, D = Yc.shape
    if T == 0:
        raise ShapeError(f"Y must have at least one frame, got shape (0, {D})")
    if not isinstance(fragments, Sequence) or isinstance(fragments, np.ndarray):
        fragments = list(fragments)
    if len(fragments) == 0:
        raise ShapeError("fragments must contain at least one fragment")
    if candidates is None:
        cand = np.arange(len(fragments), dtype=np.int64)
    else:
        cand = np.asarray(candidates, dtype=np.int64).reshape(-1)
        if cand.size == 0:
            raise ShapeError("candidates must not be empty")
        if cand.min() < 0 or cand.max() >= len(fragments):
            raise ShapeError(
                f"candidates must index fragments 0..{len(fragments) - 1}, "
                f"got range {int(cand.min())}..{int(cand.max())}"
            )
        cand = np.unique(cand)
    frags = []
    for j in cand:
        X = _as_2d(f"fragments[{int(j)}]", fragments[int(j)])
        if X.shape[0] == 0:
            raise ShapeError(f"fragments[{int(j)}] is empty (shape {X.shape})")
        if X.shape[1] != D:
            raise ShapeError(
                f"fragments[{int(j)}] has width {X.shape[1]}, Y has width {D}"
            )
        frags.append(X)
    return Yc, cand, frags


def _check_options(transition_penalty, min_ratio, max_ratio, block_rows, precision,
                   blas_threads) -> None:
    """Refuse options out of range (ShapeError), in the order `segment` lists them."""
    if transition_penalty < 0 or not math.isfinite(transition_penalty):
        raise ShapeError(f"transition_penalty must be finite and >= 0, got {transition_penalty}")
    for name, value in (("min_ratio", min_ratio), ("max_ratio", max_ratio)):
        if value is not None and (not math.isfinite(value) or value < 0):
            raise ShapeError(f"{name} must be None or a finite number >= 0, got {value}")
    if min_ratio is not None and max_ratio is not None and min_ratio > max_ratio:
        raise ShapeError(f"min_ratio {min_ratio} exceeds max_ratio {max_ratio}")
    if block_rows is not None and block_rows < 1:
        raise ShapeError(f"block_rows must be >= 1, got {block_rows}")
    if precision not in ("float64", "float32"):
        raise ShapeError(f"precision must be 'float64' or 'float32', got {precision!r}")
    if blas_threads is not None and blas_threads < 1:
        raise ShapeError(f"blas_threads must be None or >= 1, got {blas_threads}")


def _length_bounds(lens: np.ndarray, T: int, min_ratio, max_ratio):
    """Fewest and most input frames of a snippet matched to each fragment, (F,) int64 each."""
    if min_ratio is None:
        min_len = np.ones(len(lens), dtype=np.int64)
    else:
        min_len = np.maximum(1, np.ceil(min_ratio * lens - 1e-9)).astype(np.int64)
    if max_ratio is None:
        max_len = np.full(len(lens), T, dtype=np.int64)
    else:
        max_len = np.maximum(1, np.floor(max_ratio * lens + 1e-9)).astype(np.int64)
    return min_len, max_len


def _sweep(Yc, frags, lens, min_len, max_len, penalty: float, block_rows, blas_threads,
           precision):
    """The one-pass DP over every input frame, a block of local costs at a time.

    Returns the per-frame best fragment-end records ``end_cost`` (T,), ``end_frag`` (T,)
    (index into ``frags``), ``end_start`` (T,) (input frame where that occurrence
    started), and ``S``, the stacked fragment frames.
    """
    T = Yc.shape[0]
    offsets = np.zeros(len(frags), dtype=np.int64)
    offsets[1:] = np.cumsum(lens)[:-1]
    Xs = np.concatenate(frags, axis=0)
    # costs are translation invariant; centring keeps the expanded square's cancellation small
    mu = Xs.mean(axis=0)
    Xs = np.ascontiguousarray(Xs - mu)
    Yc = np.ascontiguousarray(Yc - mu)
    xx = np.einsum("ij,ij->i", Xs, Xs)
    S = Xs.shape[0]
    acc = np.empty(S, dtype=np.float64)
    start = np.empty(S, dtype=np.int64)
    end_cost = np.full(T, np.inf)
    end_frag = np.full(T, -1, dtype=np.int64)
    end_start = np.full(T, -1, dtype=np.int64)
    if block_rows is None:
        block_rows = int(np.clip(BLOCK_VALUES // S, MIN_BLOCK_ROWS, MAX_BLOCK_ROWS))
    rows = min(block_rows, T)
    dtype = np.float32 if precision == "float32" else np.float64
    Xp = Xs.astype(dtype, copy=False)
    Yp = Yc.astype(dtype, copy=False)
    yy_all = np.einsum("ij,ij->i", Yc, Yc)
    C = np.empty((rows, S), dtype=dtype)
    with _blas_limit(blas_threads):
        for p0 in range(0, T, rows):
            p1 = min(T, p0 + rows)
            Cb = C[: p1 - p0]
            np.matmul(Yp[p0:p1], Xp.T, out=Cb)
            yy = yy_all[p0:p1]
            _dp_block(
                Cb, yy, xx, p0, acc, start, end_cost, end_frag, end_start,
                offsets, lens, min_len, max_len, penalty,
            )
    return end_cost, end_frag, end_start, S


def _backtrack(end_cost, end_frag, end_start, cand, transition_penalty) -> list[Snippet]:
    """The snippets of the best segmentation, in input order, from the fragment-end records.

    A snippet's cost is its share of the total: its end record's cost minus the cost at
    the frame before it (plus the transition penalty), never below zero.
    """
    snippets: list[Snippet] = []
    p = end_cost.shape[0] - 1
    while p >= 0:
        k = int(end_frag[p])
        st = int(end_start[p])
        prev = end_cost[st - 1] + transition_penalty if st > 0 else 0.0
        cost = max(0.0, float(end_cost[p] - prev))
        snippets.append(Snippet(st, p + 1, int(cand[k]), cost))
        p = st - 1
    snippets.reverse()
    return snippets


def _blas_limit(threads: int | None):
    """Context limiting BLAS threads (no-op for ``None``)."""
    if threads is None:
        return contextlib.nullcontext()
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=int(threads), user_api="blas")


def _as_2d(name: str, A: np.ndarray) -> np.ndarray:
    arr = np.asarray(A)
    if arr.ndim != 2:
        raise ShapeError(f"{name} must have shape (n_frames, D), got {arr.shape}")
    if not np.issubdtype(arr.dtype, np.number) or np.iscomplexobj(arr):
        raise ShapeError(f"{name} must be a real numeric array, got dtype {arr.dtype}")
    arr = np.ascontiguousarray(arr, dtype=np.float64)
    if not np.isfinite(arr).all():
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise ShapeError(f"{name} has a non-finite value at frame {bad[0]}, column {bad[1]}")
    return arr


@nb.njit(cache=True, nogil=True)
def _dp_block(
    G, yy, xx, p0, acc, start, end_cost, end_frag, end_start,
    offsets, lens, min_len, max_len, penalty,
):  # pragma: no cover - compiled
    """Advance the one-pass DP over input frames ``p0 .. p0 + G.shape[0] - 1``.

    ``G[r, s] = Y[p0 + r] . X[s]``; ``acc[s]`` / ``start[s]`` hold the DP column (best
    accumulated cost of a path ending on stacked fragment frame ``s``, and the input frame
    where that path's current fragment occurrence started; -1 when unreachable) of the
    previous input frame on entry and of the last processed frame on exit. Per input
    frame the best fragment end is written to ``end_cost/end_frag/end_start``.

    Per fragment and input frame two passes: the first (no dependency between frames,
    vectorisable) takes the better of the horizontal ``(p-1, q)`` and diagonal
    ``(p-1, q-1)`` predecessors and the local cost; the second runs the serial chain of
    vertical steps ``(p, q-1)``. Ties prefer vertical, then horizontal, then diagonal.
    """
    inf = np.inf
    n_rows = G.shape[0]
    n_frag = lens.shape[0]
    n_max = 1
    for j in range(n_frag):
        if lens[j] > n_max:
            n_max = lens[j]
    best_v = np.empty(n_max)
    best_s = np.empty(n_max, dtype=np.int64)
    cost = np.empty(n_max)
    for r in range(n_rows):
        p = p0 + r
        g = G[r]
        yp = yy[r]
        enter = inf
        if p > 0:
            enter = end_cost[p - 1] + penalty
        best_end = inf
        best_frag = -1
        best_start = -1
        for j in range(n_frag):
            o = offsets[j]
            n = lens[j]
            # a path whose occurrence started before `lo` would exceed the maximum length
            lo = p + 1 - max_len[j]
            for q in range(n):
                d = yp + xx[o + q] - 2.0 * g[o + q]
                cost[q] = d if d > 0.0 else 0.0
            if p == 0:
                a = cost[0]
                acc[o] = a
                start[o] = 0
                for q in range(1, n):
                    a = a + cost[q]
                    acc[o + q] = a
                    start[o + q] = 0
            else:
                for q in range(1, n):
                    h = acc[o + q]
                    hs = start[o + q]
                    if hs < lo:
                        h = inf
                    dg = acc[o + q - 1]
                    ds = start[o + q - 1]
                    if ds < lo:
                        dg = inf
                    if dg < h:
                        h = dg
                        hs = ds
                    best_v[q] = h
                    best_s[q] = hs
                # q = 0: stay on frame 0 from p-1 (eq. 9, same fragment) or enter after
                # any fragment ended at p-1 (eq. 9, other fragment)
                a = inf
                st = -1
                if start[o] >= lo:
                    a = acc[o]
                    st = start[o]
                if enter < a:
                    a = enter
                    st = p
                a = a + cost[0]
                acc[o] = a
                start[o] = st
                for q in range(1, n):
                    b = best_v[q]
                    if b < a:
                        a = b
                        st = best_s[q]
                    a = a + cost[q]
                    acc[o + q] = a
                    start[o + q] = st
            e = acc[o + n - 1]
            if e < best_end:
                L = p - start[o + n - 1] + 1
                if L >= min_len[j] and L <= max_len[j]:
                    best_end = e
                    best_frag = j
                    best_start = start[o + n - 1]
        end_cost[p] = best_end
        end_frag[p] = best_frag
        end_start[p] = best_start
