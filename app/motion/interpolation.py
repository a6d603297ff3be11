"""Resampling and space-time interpolation of motion fragments (paper sec. 5).

Space-time interpolation, step by step
--------------------------------------
Let ``w*(n) = (p*(n), q*(n))``, ``n = 0..L-1``, be the optimal path of eq. 3
(:func:`app.motion.dtw.ssd_path`, 0-based frames).

1. **The path as a curve.** The paper reads ``(p*(n), q*(n))`` as samples of a continuous
   curve. The DTW path itself is a staircase: where one take plays at 1.8 times the speed
   of the other, the path alternates diagonal steps with runs of ``(0, 1)`` steps, and
   where one take has a whole gait cycle more than the other, it holds a frame of the
   shorter one for the length of that cycle (81 frames for Bandai's
   ``walk_normal_001`` against ``walk_sad_002``, 12 steps against 14). Played as it is,
   every corner of the staircase switches a take's playback rate between 0 and 2 within
   one frame, and a held run is swept through in a few output frames: the blend's
   joints jerk (feet and toes most, as they move fastest), p95 jerk up to 8.7 times the
   rougher seed's. We therefore play a **fitted curve** (:func:`warp_curve`): the path is
   parametrised by ``c = p + q`` (which every step increases by 1 or 2), ``p(c)`` is
   sampled at ``c = 0 .. Ti + Tj - 2`` and ``q(c) = c - p(c)``. The slope ``dp/dc`` (in
   [0, 1]) is smoothed with a Gaussian of ``WARP_SMOOTHING`` steps, clipped so that the
   ratio of the two takes' rates ``(dq/dc) / (dp/dc)`` stays within
   [1 / ``MAX_WARP_SLOPE``, ``MAX_WARP_SLOPE``] (widened when the takes' lengths alone need
   it), smoothed again, and shifted in logit space until the curve ends exactly at
   ``(Ti - 1, Tj - 1)``. The curve starts at (0, 0), is strictly increasing in both takes,
   follows the path to within a few frames where it has no long runs, and is the mirror
   image for the swapped pair. A held run longer than the rate limit allows becomes a
   stretch where the takes drift out of phase (the extra cycle is spread over a few steps
   instead of being swept through). On 60 Bandai walk pairs at alpha 0.5 the two warped
   takes lead with opposite feet in 7 % of frames when their step counts agree (6 %
   with the raw path) and 20 % when they differ (9 % with the raw path, which holds one
   take instead); a tighter limit (3) gave 18 % and 35 %, a looser one (12) let blends
   jerk again. Cutting takes into gait cycles before blending would avoid the trade.
2. **Timing of i and of j.** ``n0_k`` (``k = 0..Ti-1``) solves ``p(n0_k) = k`` and ``n1_k``
   (``k = 0..Tj-1``) solves ``q(n1_k) = k`` on the fitted curve; both curves are strictly
   increasing, so every frame has exactly one solution and both timings are strictly
   increasing. (On the raw path, where a run gives a whole interval of solutions,
   :func:`path_timings` takes the midpoint of the run.)
3. **Intermediate timing.** ``T_alpha = round((1 - alpha) Ti + alpha Tj)``, at least 2.
   Both timings are read as functions of normalised time ``u`` in [0, 1] (linear between
   their samples) and mixed, ``n_alpha(u) = (1 - alpha) n0(u) + alpha n1(u)``, at
   ``u_k = k / (T_alpha - 1)``. For ``alpha = 0`` this is exactly ``n0``, for ``alpha = 1``
   exactly ``n1``; for ``alpha`` in [0, 1] it is strictly increasing.
4. **Synthesis.** ``X_alpha(k) = (1 - alpha) X_i(p(n_alpha_k)) + alpha X_j(q(n_alpha_k))``,
   where ``X(t)`` at a fractional frame ``t`` is the linear interpolation of the two
   neighbouring frames (never the nearest frame).

Extrapolation (``alpha`` outside [0, 1], e.g. the paper's [-0.25, 1.25]) uses the same
formulas, so lengths and weights extrapolate. The mixed timing can then lose
monotonicity or leave [0, N-1] (``N = Ti + Tj - 1`` samples of the curve); we clip its
two ends to [0, N-1], raise every step of
``n_alpha`` to at least half the smallest step that occurs at ``alpha`` in [0, 1] (so it
never changes an interpolation), and rescale the steps to span the clipped ends. The warp
is therefore strictly increasing for every ``alpha`` and nothing becomes NaN.

Joint charts (blending motions)
-------------------------------
Exponential maps are locally linear, but only away from 180 degrees: a joint whose rest
rotation is near 180 degrees (Bandai's upper legs) has two far-apart exponential maps for
nearly the same rotation, and two takes may sit on different sides. Averaging those would
swing the leg through the identity. :func:`blend_motions` therefore interpolates every
joint in a *chart* centred on a reference rotation ``R_ref`` shared by both takes (the
chordal mean of all their frames, :func:`joint_charts`): ``e_rel = log(R_ref^T R)``. The
relative rotations are small, the sec. 5 formulas are applied to them unchanged, and
``R = R_ref exp(e_rel)`` maps the result back. The chart is symmetric in the two takes.

Rate columns
------------
Columns that hold a per-frame *increment* (the root's horizontal displacement and heading
change in :mod:`app.motion.pose`) must not be sampled like poses: when a warp plays a
fragment slower, each output frame covers less of the source motion. Such columns (the
``rate_columns`` argument) are integrated over frames, the integral is sampled at the
warped times like any pose column and differentiated again; row 0 copies row 1, as in
:func:`app.motion.pose.encode`. With an identity warp this returns the input exactly.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.optimize import brentq

from app.motion import pose
from app.motion.dtw import ssd_path
from app.motion.errors import MotionError, ShapeError, SkeletonMismatch
from app.motion.rotations import expmap_continuous, expmap_to_matrix, matrix_to_expmap
from app.motion.skeleton import Motion

__all__ = [
    "ALPHA_LIMITS",
    "resample",
    "sample_frames",
    "path_timings",
    "warp_curve",
    "blend_length",
    "space_time_warp",
    "space_time_interpolate",
    "blend_motions",
    "flat_pose_vector",
    "joint_charts",
    "to_chart",
    "from_chart",
]

#: Interpolation weights accepted by the functions here (the paper uses [-0.25, 1.25]).
ALPHA_LIMITS = (-1.0, 2.0)
#: Smallest warp step allowed when extrapolating, as a fraction of the smallest step that
#: occurs for weights in [0, 1].
MIN_STEP_FRACTION = 0.5
#: Standard deviation of the Gaussian that smooths the warp curve's slope, in steps of its
#: parameter ``c = p + q`` (8 steps: about 4 frames of each take, a quarter of a walking
#: step at 30 fps); it removes the DTW path's staircase (module notes, step 1).
WARP_SMOOTHING = 8.0
#: Largest ratio of the two takes' playback rates along the warp curve (module notes,
#: step 1: the trade between smooth rates and steps kept in phase).
MAX_WARP_SLOPE = 8.0


# --------------------------------------------------------------------------- validation


def _as_frames(X, name: str) -> np.ndarray:
    try:
        A = np.asarray(X, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"{name} must be a numeric (n_frames, n_dims) array: {exc}") from exc
    if A.ndim != 2 or A.shape[0] < 1 or A.shape[1] < 1:
        raise ShapeError(f"{name} must have shape (n_frames, n_dims), got {A.shape}")
    if not np.isfinite(A).all():
        bad = np.argwhere(~np.isfinite(A))[0]
        raise ShapeError(f"{name} has a non-finite value at frame {bad[0]}, column {bad[1]}")
    return np.ascontiguousarray(A)


def _as_alpha(alpha) -> float:
    try:
        a = float(alpha)
    except (TypeError, ValueError) as exc:
        raise MotionError(f"alpha must be a number, got {alpha!r}") from exc
    lo, hi = ALPHA_LIMITS
    if not np.isfinite(a) or not lo <= a <= hi:
        raise MotionError(f"alpha must be a finite number in [{lo}, {hi}], got {alpha!r}")
    return a


def _as_rate_columns(rate_columns, D: int) -> np.ndarray:
    if rate_columns is None:
        return np.zeros(0, dtype=np.int64)
    cols = np.arange(D)[rate_columns] if isinstance(rate_columns, slice) else rate_columns
    cols = np.asarray(cols)
    if cols.ndim != 1 or (cols.size and not np.issubdtype(cols.dtype, np.integer)):
        raise ShapeError(
            f"rate_columns must be a slice or a 1-D list of column indices, got {cols}"
        )
    if cols.size and (cols.min() < -D or cols.max() >= D):
        raise ShapeError(f"rate_columns {cols.tolist()} out of range for {D} columns")
    return np.unique(cols.astype(np.int64) % D)


def _as_path(path, Ti: int, Tj: int) -> np.ndarray:
    """Check a warping path against eq. 4-5 and return it as (L, 2) int64."""
    w = np.asarray(path)
    if w.ndim != 2 or w.shape[1] != 2 or w.shape[0] < 1:
        raise ShapeError(f"path must have shape (L, 2), got {w.shape}")
    if not np.issubdtype(w.dtype, np.integer):
        if not np.all(np.isfinite(w)) or np.any(w != np.round(w)):
            raise ShapeError("path must hold integer frame indices")
    w = w.astype(np.int64)
    if tuple(w[0]) != (0, 0) or tuple(w[-1]) != (Ti - 1, Tj - 1):
        raise ShapeError(
            f"path must run from (0, 0) to ({Ti - 1}, {Tj - 1}) (eq. 4), "
            f"got {tuple(w[0])} to {tuple(w[-1])}"
        )
    steps = np.diff(w, axis=0)
    ok = ((steps == 0) | (steps == 1)).all(axis=1) & (steps.sum(axis=1) > 0)
    if not ok.all():
        n = int(np.argmin(ok))
        raise ShapeError(
            f"path step {n} -> {n + 1} is {tuple(steps[n])}; eq. 5 allows (1, 0), (1, 1), (0, 1)"
        )
    return w


# --------------------------------------------------------------------------- sampling


def _sample(X: np.ndarray, t: np.ndarray) -> np.ndarray:
    """X at fractional frames t (clean inputs; t within [0, T-1]), linear between frames."""
    T = X.shape[0]
    if T == 1:
        return np.repeat(X, t.shape[0], axis=0)
    t = np.clip(t, 0.0, T - 1.0)
    i0 = np.minimum(np.floor(t).astype(np.int64), T - 2)
    w = (t - i0)[:, None]
    return X[i0] * (1.0 - w) + X[i0 + 1] * w


def _sample_with_rates(X: np.ndarray, t: np.ndarray, rates: np.ndarray) -> np.ndarray:
    """Like ``_sample``, but columns ``rates`` are integrated, sampled and differentiated."""
    out = _sample(X, t)
    if rates.size == 0:
        return out
    integral = np.zeros((X.shape[0], rates.size))
    np.cumsum(X[1:, rates], axis=0, out=integral[1:])
    C = _sample(integral, t)
    if t.shape[0] > 1:
        out[1:, rates] = C[1:] - C[:-1]
        out[0, rates] = out[1, rates]
    else:
        out[0, rates] = X[0, rates]
    return out


def sample_frames(X, t, *, rate_columns=None) -> np.ndarray:
    """Sample a fragment at fractional frame times, linearly between frames.

    Parameters
    ----------
    X : array_like, shape (T, D)
        The fragment.
    t : array_like, shape (K,)
        Frame times in [0, T-1] (values outside are clipped).
    rate_columns : slice or sequence of int, optional
        Per-frame increment columns (see the module notes).

    Returns
    -------
    numpy.ndarray, shape (K, D)

    Examples
    --------
    >>> sample_frames([[0.0], [10.0]], [0.0, 0.25, 1.0]).ravel().tolist()
    [0.0, 2.5, 10.0]
    """
    X = _as_frames(X, "X")
    t = np.asarray(t, dtype=np.float64)
    if t.ndim != 1 or t.size < 1 or not np.isfinite(t).all():
        raise ShapeError(f"t must be a finite 1-D array of frame times, got shape {t.shape}")
    return _sample_with_rates(X, t, _as_rate_columns(rate_columns, X.shape[1]))


def resample(X, n_frames: int, *, rate_columns=None) -> np.ndarray:
    """Resample a fragment to ``n_frames`` frames spread evenly over its duration.

    Output frame ``k`` is the input at time ``k * (T - 1) / (n_frames - 1)``, linear
    between frames, so the first and last frames are kept exactly.

    Parameters
    ----------
    X : array_like, shape (T, D)
    n_frames : int
        At least 1 (one frame gives the first frame).
    rate_columns : slice or sequence of int, optional
        Per-frame increment columns, rescaled to the new frame spacing (module notes).

    Returns
    -------
    numpy.ndarray, shape (n_frames, D)

    Examples
    --------
    >>> resample([[0.0], [1.0], [4.0]], 5).ravel().tolist()
    [0.0, 0.5, 1.0, 2.5, 4.0]
    """
    X = _as_frames(X, "X")
    n = int(n_frames)
    if n != n_frames or n < 1:
        raise ShapeError(f"n_frames must be a positive integer, got {n_frames!r}")
    T = X.shape[0]
    t = np.linspace(0.0, T - 1.0, n) if n > 1 else np.zeros(1)
    return _sample_with_rates(X, t, _as_rate_columns(rate_columns, X.shape[1]))


def flat_pose_vector(P, n_frames: int, *, columns: str = "all") -> np.ndarray:
    """Resample a pose array to ``n_frames`` and flatten it frame-major.

    Parameters
    ----------
    P : array_like, shape (F, 3J + 4)
        Pose array from :func:`app.motion.pose.encode` (or a blend).
    n_frames : int
        Common length, so vectors of different fragments line up.
    columns : {"all", "content"}
        As in :func:`app.motion.pose.flatten_pose`.

    Returns
    -------
    numpy.ndarray, shape (n_frames * D',)
        The root displacement and heading columns are resampled as rates.
    """
    P = _as_frames(P, "P")
    D = P.shape[1]
    if D < 7 or (D - 4) % 3:
        raise ShapeError(f"pose array must have shape (F, 3J + 4), got {P.shape}")
    J3 = D - len(pose.ROOT_FEATURES)
    rates = [J3 + pose.ROOT_DX, J3 + pose.ROOT_DZ, J3 + pose.ROOT_DYAW]
    return pose.flatten_pose(resample(P, n_frames, rate_columns=rates), columns=columns)


# --------------------------------------------------------------------------- warps


def path_timings(path) -> tuple[np.ndarray, np.ndarray]:
    """The timings ``n0`` and ``n1`` of sec. 5 on the raw path (module notes, step 2).

    The blend uses the same equations on the fitted curve (:func:`warp_curve`), where each
    frame has a single solution; this is the raw-path reading, for inspecting a path.

    Parameters
    ----------
    path : array_like, shape (L, 2), int
        A valid eq. 4-5 path (``path[-1] + 1`` gives the lengths Ti, Tj).

    Returns
    -------
    n0 : numpy.ndarray, shape (Ti,)
        ``p*(n0[k]) = k``: the midpoint of the run where the path stays on frame k of X_i.
    n1 : numpy.ndarray, shape (Tj,)
        ``q*(n1[k]) = k``, likewise for X_j.

    Examples
    --------
    >>> n0, n1 = path_timings([[0, 0], [1, 0], [1, 1], [1, 2], [2, 3]])
    >>> n0.tolist(), n1.tolist()
    ([0.0, 2.0, 4.0], [0.5, 2.0, 3.0, 4.0])
    """
    w = np.asarray(path)
    if w.ndim != 2 or w.shape[1] != 2 or w.shape[0] < 1:
        raise ShapeError(f"path must have shape (L, 2), got {w.shape}")
    w = _as_path(w, int(w[-1, 0]) + 1, int(w[-1, 1]) + 1)
    return _run_midpoints(w[:, 0]), _run_midpoints(w[:, 1])


def _run_midpoints(p: np.ndarray) -> np.ndarray:
    k = np.arange(p[-1] + 1)
    first = np.searchsorted(p, k, side="left")
    last = np.searchsorted(p, k, side="right") - 1
    return 0.5 * (first + last)


def _fit_curve(w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``p(c)`` and ``q(c)`` of the fitted warp curve at ``c = 0 .. Ti + Tj - 2`` (step 1)."""
    Ti, Tj = int(w[-1, 0]) + 1, int(w[-1, 1]) + 1
    c = np.arange(Ti + Tj - 1, dtype=np.float64)
    p = np.interp(c, w.sum(axis=1).astype(np.float64), w[:, 0].astype(np.float64))
    if Ti == 1 or Tj == 1:
        return p, c - p  # one take is a single frame: nothing to smooth
    total = Ti - 1.0
    mean = total / c[-1]
    lo = min(1.0 / (1.0 + MAX_WARP_SLOPE), 0.9 * min(mean, 1.0 - mean))
    d = gaussian_filter1d(np.diff(p), WARP_SMOOTHING, mode="nearest", truncate=3.0)
    d = gaussian_filter1d(np.clip(d, lo, 1.0 - lo), WARP_SMOOTHING, mode="nearest", truncate=3.0)
    d = _slopes_with_sum(d, lo, total)
    p = np.concatenate(([0.0], np.cumsum(d)))
    p *= total / p[-1]
    p[-1] = total
    return p, c - p


def _slopes_with_sum(d: np.ndarray, lo: float, total: float) -> np.ndarray:
    """Slopes in (lo, 1 - lo) summing to ``total``: ``d`` shifted by one logit offset.

    The offset for the swapped takes (slopes ``1 - d``) is the negative one, so the fit
    stays the mirror image of itself.
    """
    width = 1.0 - 2.0 * lo
    x = np.clip((d - lo) / width, 1e-12, 1.0 - 1e-12)
    z = np.log(x) - np.log1p(-x)

    def excess(theta: float) -> float:
        return float(np.sum(lo + width / (1.0 + np.exp(-(z + theta))))) - total

    theta = brentq(excess, -100.0, 100.0, xtol=1e-14, rtol=4 * np.finfo(float).eps)
    return lo + width / (1.0 + np.exp(-(z + theta)))


def _curve_timings(v: np.ndarray, T: int) -> np.ndarray:
    """Curve parameters at which the strictly increasing ``v`` passes frames 0 .. T-1."""
    c = np.arange(v.shape[0], dtype=np.float64)
    if T == 1:
        return np.array([0.5 * c[-1]])  # a single frame: the middle of the curve
    return np.interp(np.arange(T, dtype=np.float64), v, c)


def warp_curve(path) -> tuple[np.ndarray, np.ndarray]:
    """The smooth, strictly increasing warp curve fitted to a DTW path (module notes, step 1).

    Parameters
    ----------
    path : array_like, shape (L, 2), int
        A valid eq. 4-5 path between fragments of Ti and Tj frames.

    Returns
    -------
    p, q : numpy.ndarray, each shape (Ti + Tj - 1,)
        Fractional frames of X_i and X_j at the curve parameter ``c = 0, 1, ...``;
        ``p + q = c``, both start at 0 and end at ``Ti - 1`` and ``Tj - 1``, and (when both
        fragments have two frames or more) both increase strictly, at rates whose ratio
        stays within ``MAX_WARP_SLOPE`` (or what the lengths need).
    """
    w = np.asarray(path)
    if w.ndim != 2 or w.shape[1] != 2 or w.shape[0] < 1:
        raise ShapeError(f"path must have shape (L, 2), got {w.shape}")
    return _fit_curve(_as_path(w, int(w[-1, 0]) + 1, int(w[-1, 1]) + 1))


def blend_length(n_i, n_j, alpha):
    """Frames of the blend of fragments of ``n_i`` and ``n_j`` frames at ``alpha``.

    ``T_alpha = max(2, round((1 - alpha) n_i + alpha n_j))`` (halves to even), known before
    anything is blended; :func:`space_time_interpolate` and :func:`blend_motions` return
    this many frames. Accepts scalars or arrays that broadcast (int64 array, or an int for
    scalar input).

    Examples
    --------
    >>> blend_length(100, 20, 0.5), blend_length(100, 20, 1.25)
    (60, 2)
    >>> blend_length([40, 40], [30, 50], [0.25, -0.25]).tolist()
    [38, 38]
    """
    a = np.asarray(alpha, dtype=np.float64)
    t = np.maximum(2, np.rint((1.0 - a) * np.asarray(n_i) + a * np.asarray(n_j)))
    t = t.astype(np.int64)
    return int(t) if t.ndim == 0 else t


def _warp(w: np.ndarray, alpha: float) -> tuple[np.ndarray, np.ndarray]:
    """Fractional frame times (s_i, s_j) of the alpha-timing, each (T_alpha,)."""
    Ti, Tj = int(w[-1, 0]) + 1, int(w[-1, 1]) + 1
    p, q = _fit_curve(w)
    N = p.shape[0]
    T_alpha = blend_length(Ti, Tj, alpha)
    n0, n1 = _curve_timings(p, Ti), _curve_timings(q, Tj)
    u = np.linspace(0.0, 1.0, T_alpha)
    a0 = np.interp(u * (Ti - 1), np.arange(Ti), n0)
    a1 = np.interp(u * (Tj - 1), np.arange(Tj), n1)
    n = (1.0 - alpha) * a0 + alpha * a1
    if N > 1:
        n = _keep_monotone(n, a0, a1, N)
    else:
        n = np.zeros(T_alpha)
    grid = np.arange(N, dtype=np.float64)
    return np.interp(n, grid, p), np.interp(n, grid, q)


def _keep_monotone(n: np.ndarray, a0: np.ndarray, a1: np.ndarray, L: int) -> np.ndarray:
    """Clip the ends of the warp to [0, L-1] and keep every step positive (module notes).

    ``L`` is the number of samples of the warp curve.
    """
    steps = np.diff(n)
    mins = [np.diff(a).min() for a in (a0, a1) if np.diff(a).min() > 0.0]
    floor = MIN_STEP_FRACTION * min(mins) if mins else 0.0
    start = min(max(n[0], 0.0), L - 1.0)
    end = min(max(n[-1], 0.0), L - 1.0)
    if start == n[0] and end == n[-1] and steps.min() >= floor and steps.min() > 0.0:
        return n  # always the case for alpha in [0, 1]
    if end - start <= 0.0:
        start, end = 0.0, L - 1.0
    steps = np.maximum(steps, floor if floor > 0.0 else 1.0)
    cum = np.concatenate(([0.0], np.cumsum(steps)))
    return start + (end - start) * (cum / cum[-1])


def space_time_warp(path, alpha: float) -> tuple[np.ndarray, np.ndarray]:
    """The intermediate time warp of sec. 5 as fractional frame times of both fragments.

    Parameters
    ----------
    path : array_like, shape (L, 2), int
        A valid eq. 4-5 path between fragments of Ti and Tj frames.
    alpha : float
        Interpolation weight (see ``ALPHA_LIMITS``).

    Returns
    -------
    s_i, s_j : numpy.ndarray, each shape (T_alpha,)
        ``p(n_alpha_k)`` and ``q(n_alpha_k)`` on the fitted curve (:func:`warp_curve`):
        non-decreasing frame times in [0, Ti-1]
        and [0, Tj-1]; ``T_alpha = max(2, round((1 - alpha) Ti + alpha Tj))``.
    """
    a = _as_alpha(alpha)
    w = np.asarray(path)
    if w.ndim != 2 or w.shape[1] != 2 or w.shape[0] < 1:
        raise ShapeError(f"path must have shape (L, 2), got {w.shape}")
    w = _as_path(w, int(w[-1, 0]) + 1, int(w[-1, 1]) + 1)
    return _warp(w, a)


def space_time_interpolate(Xi, Xj, alpha: float, path=None, *, rate_columns=None) -> np.ndarray:
    """Space-time interpolation of two content-matching fragments (paper sec. 5).

    Parameters
    ----------
    Xi : array_like, shape (Ti, D)
        First fragment (weight ``1 - alpha``).
    Xj : array_like, shape (Tj, D)
        Second fragment (weight ``alpha``), same columns.
    alpha : float
        Interpolation weight; [0, 1] interpolates, values outside (the paper uses
        [-0.25, 1.25]) extrapolate both timing and poses. Must lie in ``ALPHA_LIMITS``.
    path : array_like, shape (L, 2), int, optional
        The alignment ``w*``. Default: ``ssd_path(Xi, Xj)`` on all columns; pass the path
        computed on content features when the arrays carry more (see ``blend_motions``).
    rate_columns : slice or sequence of int, optional
        Per-frame increment columns (module notes).

    Returns
    -------
    numpy.ndarray, shape (T_alpha, D)
        ``X_alpha``, with ``T_alpha = max(2, round((1 - alpha) Ti + alpha Tj))``. At
        ``alpha = 0`` it equals ``Xi`` and at ``alpha = 1`` ``Xj`` (when those have at
        least 2 frames).

    Raises
    ------
    ShapeError
        Bad arrays or a path that breaks eq. 4-5.
    MotionError
        ``alpha`` not a finite number within ``ALPHA_LIMITS``.
    """
    Xi = _as_frames(Xi, "Xi")
    Xj = _as_frames(Xj, "Xj")
    if Xi.shape[1] != Xj.shape[1]:
        raise ShapeError(
            f"Xi and Xj must have the same number of columns, got {Xi.shape[1]} and {Xj.shape[1]}"
        )
    a = _as_alpha(alpha)
    rates = _as_rate_columns(rate_columns, Xi.shape[1])
    if path is None:
        _, w = ssd_path(Xi, Xj)
    else:
        w = _as_path(path, Xi.shape[0], Xj.shape[0])
    s_i, s_j = _warp(w, a)
    Yi = _sample_with_rates(Xi, s_i, rates)
    Yj = _sample_with_rates(Xj, s_j, rates)
    return (1.0 - a) * Yi + a * Yj


# --------------------------------------------------------------------------- joint charts


def _pose_width_joints(P: np.ndarray, name: str) -> int:
    D = P.shape[1]
    if D < 7 or (D - len(pose.ROOT_FEATURES)) % 3:
        raise ShapeError(f"{name} must have shape (F, 3J + 4), got {P.shape}")
    return (D - len(pose.ROOT_FEATURES)) // 3


def joint_charts(poses) -> np.ndarray:
    """Reference rotation of every joint: the chordal mean over all frames of all poses.

    Parameters
    ----------
    poses : sequence of array_like, each shape (F_k, 3J + 4)
        Pose arrays (:func:`app.motion.pose.encode`) on one skeleton.

    Returns
    -------
    numpy.ndarray, shape (J, 3, 3)
        Rotation matrices: the projection onto SO(3) of the sum of each joint's rotation
        matrices (the rotation nearest their mean in the Frobenius norm).
    """
    arrays = [_as_frames(P, f"poses[{k}]") for k, P in enumerate(poses)]
    if not arrays:
        raise ShapeError("joint_charts needs at least one pose array")
    J = _pose_width_joints(arrays[0], "poses[0]")
    S = np.zeros((J, 3, 3))
    for k, P in enumerate(arrays):
        if _pose_width_joints(P, f"poses[{k}]") != J:
            raise ShapeError(f"poses[{k}] has {P.shape[1]} columns, poses[0] {arrays[0].shape[1]}")
        S += expmap_to_matrix(P[:, : 3 * J].reshape(-1, J, 3)).sum(axis=0)
    U, _, Vt = np.linalg.svd(S)
    U[:, :, -1] *= np.sign(np.linalg.det(U @ Vt))[:, None]
    return U @ Vt


def _as_charts(charts, J: int) -> np.ndarray:
    C = np.asarray(charts, dtype=np.float64)
    if C.shape != (J, 3, 3) or not np.isfinite(C).all():
        raise ShapeError(f"charts must be finite rotations of shape ({J}, 3, 3), got {C.shape}")
    return C


def to_chart(P, charts) -> np.ndarray:
    """Pose array with joint columns re-expressed as ``log(R_ref^T R)`` (continuous).

    Parameters
    ----------
    P : array_like, shape (F, 3J + 4)
    charts : array_like, shape (J, 3, 3)
        From :func:`joint_charts`.

    Returns
    -------
    numpy.ndarray, shape (F, 3J + 4)
        Root columns unchanged.
    """
    P = _as_frames(P, "P")
    J = _pose_width_joints(P, "P")
    C = _as_charts(charts, J)
    F = P.shape[0]
    R = expmap_to_matrix(P[:, : 3 * J].reshape(F, J, 3))
    rel = np.swapaxes(C, -1, -2)[None] @ R
    out = P.copy()
    out[:, : 3 * J] = expmap_continuous(matrix_to_expmap(rel)).reshape(F, 3 * J)
    return out


def from_chart(Q, charts) -> np.ndarray:
    """Inverse of :func:`to_chart`: joint columns back to continuous exponential maps."""
    Q = _as_frames(Q, "Q")
    J = _pose_width_joints(Q, "Q")
    C = _as_charts(charts, J)
    F = Q.shape[0]
    R = C[None] @ expmap_to_matrix(Q[:, : 3 * J].reshape(F, J, 3))
    out = Q.copy()
    out[:, : 3 * J] = expmap_continuous(matrix_to_expmap(R)).reshape(F, 3 * J)
    return out


def blend_motions(
    mi: Motion,
    mj: Motion,
    alpha: float,
    *,
    path=None,
    weights: Sequence[float] | None = None,
) -> Motion:
    """Space-time blend of two motions on the same skeleton.

    Both motions are encoded with :func:`app.motion.pose.encode` and moved into their
    common joint charts (module notes), aligned with ``ssd_path`` on
    :func:`app.motion.pose.content_features` of the charted arrays (joint rotations only,
    so where and which way the takes walk does not matter), and the whole pose array is
    interpolated, root height and the root's displacement and heading rates included
    (the rates as rate columns). The result is decoded on ``mi``'s skeleton, frame time
    and start position/heading.

    Parameters
    ----------
    mi, mj : Motion
        The two takes; their skeleton signatures must agree.
    alpha : float
        Interpolation weight (see ``space_time_interpolate``).
    path : array_like, shape (L, 2), int, optional
        A precomputed alignment of the two motions' frames.
    weights : sequence of float, shape (J,), optional
        Joint weights for the alignment (``content_features``).

    Returns
    -------
    Motion
        ``T_alpha`` frames.

    Raises
    ------
    SkeletonMismatch
        If the skeletons cannot be blended.
    """
    for name, m in (("mi", mi), ("mj", mj)):
        if not isinstance(m, Motion):
            raise ShapeError(f"{name} must be a Motion, got {type(m).__name__}")
    if mi.skeleton.signature() != mj.skeleton.signature():
        raise SkeletonMismatch(
            "cannot blend motions on different skeletons (joint names, parents or "
            "channel layout differ)"
        )
    layout = pose.pose_layout(mi.skeleton)
    Pi = pose.encode(mi)
    Pj = pose.encode(mj)
    charts = joint_charts([Pi, Pj])
    Qi = to_chart(Pi, charts)
    Qj = to_chart(Pj, charts)
    if path is None:
        _, path = ssd_path(pose.content_features(Qi, weights), pose.content_features(Qj, weights))
    J3 = 3 * layout.n_joints
    rates = [J3 + pose.ROOT_DX, J3 + pose.ROOT_DZ, J3 + pose.ROOT_DYAW]
    Q = space_time_interpolate(Qi, Qj, alpha, path, rate_columns=rates)
    return pose.decode(from_chart(Q, charts), mi)
