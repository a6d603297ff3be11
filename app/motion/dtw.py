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
    The symmetric (N, N) SSD matrix of N fragments, parallel over fragments.

The exact K nearest neighbours of each fragment without all pairs are
`app.motion.dtw_neighbours.ssd_neighbours`; the numba kernels that both modules call (local
costs, the recurrence, the backtrack, the product micro-kernels) are in
`app.motion.dtw_kernels`, and those of the all-pairs matrix in `app.motion.dtw_lanes`.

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
the common mean of the fragments (the costs are translation invariant and the centring
keeps the cancellation error small), clipped at zero. The recurrence
``A(p, q) = d(p, q) + min(A(p-1, q), A(p-1, q-1), A(p, q-1))`` is latency bound along a row,
so the kernels advance four rows at once, skewed by one column, keeping four independent
chains in flight, and form each local cost from its product in the same pass.

``ssd``, ``ssd_path`` and ``local_costs`` (one pair) run in one numba call each
(``_pair_ssd``, ``_pair_path``, ``_pair_costs``): centring, the second fragment transposed,
the products, the recurrence and (``ssd_path``) the backtrack over the whole table. The
products come from ``_gram_cols``, which sweeps three rows of the table at a time along
contiguous rows of the transposed fragment and sums each product in ascending column order
with fused multiply-adds, the order of a BLAS dot product (so its products equal OpenBLAS's
bit for bit). Measured single-threaded on 120 x 66 and 240 x 66 fragments: 28-33 GFLOP/s
against 36-39 for OpenBLAS and 19-21 for the 4 x 4 register-blocked ``_gram_rows`` of the
K-NN search.
BLAS itself is not called for one pair: a multi-threaded BLAS on a shared 2-core machine
was measured up to 100x *slower* for fragment-sized products (its threads wait to be
scheduled), limiting it through ``threadpoolctl`` costs 30-130 us per call, and
``openblas_set_num_threads_local`` of numpy's bundled OpenBLAS was found to be process-wide.

``ssd_matrix`` runs on a small thread pool (``numba.get_num_threads()`` threads), one task
per fragment against all later ones (`app.motion.dtw_lanes`): the fragments are sorted by
length and taken in groups of four whose frames are interleaved, so one single-threaded BLAS
product of a fragment with a group (numpy's ``matmul``, near one core's BLAS rate at these
sizes) holds four pairs' tables side by side, and a ``nogil`` numba kernel runs their
recurrences at once in SIMD lanes (0.42 ns per cell against 1.25 for the four-row kernel;
the same operations in the same order, so each value equals the one-pair kernels' on the
same products). BLAS is limited to one thread for the call (``threadpoolctl``); numba's own
``np.dot`` is not used because a kernel calling it cannot be cached. Measured by CPU time
on 60 / 300 fragments of 100-140 frames: 0.125 s / 2.95 s against 0.137 s / 3.18 s for the
earlier design (runs of about 512 frames multiplied in one BLAS call per pair of runs, then
the four-row recurrence: products 104 ms at 35 GFLOP/s, recurrences 32 ms for 60
fragments). The products now take about 85 % of the CPU time. Tried and dropped: one task
per row of pairs with ``_gram_cols`` tables in L2 (about 20 % more CPU time: its product
rate is below BLAS's), per-fragment product strips on the diagonal runs (no gain), runs of
128-768 frames, and the four-lane recurrence run in place inside a wider block product or on
a copy of it (1.2-1.4 ns per cell in place, where the compiler kept the loop scalar; the
copy costs 0.6 ns per cell).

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

from app.motion.dtw_kernels import _pair_costs, _pair_path, _pair_ssd
from app.motion.dtw_lanes import LANES, _lanes_pair, sorted_operands
from app.motion.errors import ShapeError

__all__ = ["local_costs", "ssd", "ssd_path", "ssd_matrix", "threading_layer"]

logger = logging.getLogger(__name__)

#: Threading layers in the order we prefer them (see the module docstring).
PREFERRED_THREADING_LAYERS = ("omp", "workqueue", "tbb")
_NUMBA_DEFAULT_PRIORITY = ["tbb", "omp", "workqueue"]
#: ``ssd_matrix`` reports progress about this many times ...
PROGRESS_STEPS = 10
#: ... but at most once per this many pairs (and always when done).
PAIRS_PER_REGION_MIN = 256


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
    """Both fragments as clean arrays; finiteness is checked later by ``_checked``."""
    X = _as_sequence(X, "X", check_finite=False)
    Y = _as_sequence(Y, "Y", check_finite=False)
    if X.shape[1] != Y.shape[1]:
        raise ShapeError(
            f"X and Y must have the same number of columns, got {X.shape[1]} and {Y.shape[1]}"
        )
    return X, Y


def _as_sequences(seqs: Sequence, *, at_least: int) -> list[np.ndarray]:
    """Every fragment as a clean (T_k, D) array, all of one width, at least ``at_least``."""
    arrays = [_as_sequence(s, f"seqs[{k}]") for k, s in enumerate(seqs)]
    if len(arrays) < at_least:
        what = {1: "one fragment", 2: "two fragments"}.get(at_least, f"{at_least} fragments")
        raise ShapeError(f"seqs must contain at least {what}")
    width = arrays[0].shape[1]
    for k, A in enumerate(arrays):
        if A.shape[1] != width:
            raise ShapeError(f"seqs[{k}] has {A.shape[1]} columns but seqs[0] has {width}")
    return arrays


def _stacked(arrays: list[np.ndarray], mean: np.ndarray | None = None):
    """All fragments' frames in one centred array, with their lengths, offsets and norms.

    Returns ``lengths`` (N,) int64, ``offsets`` (N + 1,) int64 (fragment ``k`` is rows
    ``offsets[k]:offsets[k + 1]``), ``X`` (sum of lengths, D) minus ``mean`` (default: its
    mean over all frames), ``sq`` the squared norm of every row of ``X``, and the mean
    taken out.
    """
    N = len(arrays)
    lengths = np.array([A.shape[0] for A in arrays], dtype=np.int64)
    offsets = np.zeros(N + 1, dtype=np.int64)
    np.cumsum(lengths, out=offsets[1:])
    Xall = np.concatenate(arrays, axis=0)
    if mean is None:
        mean = Xall.mean(axis=0)
    Xall -= mean
    sq = np.einsum("ij,ij->i", Xall, Xall)
    return lengths, offsets, Xall, sq, mean


def _norm_factor(Ti: int, Tj: int, normalise: bool) -> float:
    return 2.0 / (Ti + Tj) if normalise else 1.0


# --------------------------------------------------------------------------- local costs


def _checked(result: tuple, X: np.ndarray, Y: np.ndarray) -> tuple:
    """``result`` of a one-pair kernel, whose last item is the sum of the centred row norms.

    Raises ShapeError for non-finite input: a NaN or infinity anywhere makes that sum
    non-finite, and only then are the inputs searched for the culprit.
    """
    if not np.isfinite(result[-1]):
        _check_finite(X, "X")
        _check_finite(Y, "Y")
        raise ShapeError("X and Y hold values too large to square (|x| > 1e150)")
    return result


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
    return _checked(_pair_costs(X, Y), X, Y)[0]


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
    cost = float(_checked(_pair_ssd(X, Y), X, Y)[0])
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
    cost, path, _ = _checked(_pair_path(X, Y), X, Y)
    return float(cost) * _norm_factor(X.shape[0], Y.shape[0], normalise), path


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
    arrays = _as_sequences(seqs, at_least=1)
    N = len(arrays)
    out = np.zeros((N, N))
    total = N * (N - 1) // 2
    if total == 0:
        return out
    lengths, offsets, Xall, sq, _ = _stacked(arrays)
    order, Ls, so, Xs, sqs, Yi, syi, goff = sorted_operands(lengths, offsets, Xall, sq)
    n_groups = len(goff) - 1
    scratch = threading.local()  # one table buffer per thread (no page faults per pair)
    largest = int(Ls[-1]) * int((goff[1:] - goff[:-1]).max())

    def run(a: int) -> None:
        """Position ``a`` against every later one: one product and one kernel per group."""
        buf = getattr(scratch, "buf", None)
        if buf is None or buf.size < largest:
            buf = scratch.buf = np.empty(largest)
        rows = Xs[so[a] : so[a + 1]]
        for g in range((a + 1) // LANES, n_groups):
            T = buf[: rows.shape[0] * (goff[g + 1] - goff[g])].reshape(rows.shape[0], -1)
            np.matmul(rows, Yi[goff[g] : goff[g + 1]].T, out=T)
            _lanes_pair(T, sqs, so, syi, goff, Ls, a, g, order, out)

    tasks = range(N - 1)  # the shortest fragments first: most later ones, so most work
    n_threads = max(1, min(numba.get_num_threads(), len(tasks)))
    step = max(PAIRS_PER_REGION_MIN, -(-total // PROGRESS_STEPS))
    done, reported = 0, 0
    with _single_threaded_blas(), ThreadPoolExecutor(n_threads) as pool:
        for a, _ in zip(tasks, pool.map(run, tasks), strict=True):
            done += N - 1 - a
            due = done - reported >= step or done == total
            if progress is not None and done > reported and due:
                progress(done, total)
                reported = done
    out = out + out.T
    if normalise:
        out *= 2.0 / (lengths[:, None] + lengths[None, :])
    return out
