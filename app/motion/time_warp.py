"""The time warp of space-time interpolation (paper sec. 5, steps 1-3), and blend lengths.

Let ``w*(n) = (p*(n), q*(n))``, ``n = 0..L-1``, be the optimal path of eq. 3
(:func:`app.motion.dtw.ssd_path`, 0-based frames). This module turns it into the
fractional frame times at which :func:`app.motion.interpolation.space_time_interpolate`
samples both fragments (step 4 there).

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

Extrapolation (``alpha`` outside [0, 1], e.g. the paper's [-0.25, 1.25]) uses the same
formulas, so lengths and weights extrapolate. The mixed timing can then lose
monotonicity or leave [0, N-1] (``N = Ti + Tj - 1`` samples of the curve); we clip its
two ends to [0, N-1], raise every step of
``n_alpha`` to at least half the smallest step that occurs at ``alpha`` in [0, 1] (so it
never changes an interpolation), and rescale the steps to span the clipped ends. The warp
is therefore strictly increasing for every ``alpha`` and nothing becomes NaN.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.optimize import brentq

from app.motion.errors import MotionError, ShapeError

__all__ = [
    "ALPHA_LIMITS",
    "MAX_WARP_SLOPE",
    "path_timings",
    "warp_curve",
    "blend_length",
    "space_time_warp",
]

#: Interpolation weights the warp and the interpolation accept (the paper uses [-0.25, 1.25]).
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

def _as_alpha(alpha) -> float:
    try:
        a = float(alpha)
    except (TypeError, ValueError) as exc:
        raise MotionError(f"alpha must be a number, got {alpha!r}") from exc
    lo, hi = ALPHA_LIMITS
    if not np.isfinite(a) or not lo <= a <= hi:
        raise MotionError(f"alpha must be a finite number in [{lo}, {hi}], got {alpha!r}")
    return a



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
