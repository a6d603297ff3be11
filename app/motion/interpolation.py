"""Space-time interpolation of motion fragments (paper sec. 5).

Space-time interpolation, step by step
--------------------------------------
Let ``w*(n) = (p*(n), q*(n))``, ``n = 0..L-1``, be the optimal path of eq. 3
(:func:`app.motion.dtw.ssd_path`, 0-based frames).

1. **The path as a curve.** A smooth, strictly increasing curve is fitted to the DTW
   path's staircase (`app.motion.time_warp.warp_curve`).
2. **Timing of i and of j.** The curve parameters at which it passes each frame of X_i
   and of X_j.
3. **Intermediate timing.** ``T_alpha = round((1 - alpha) Ti + alpha Tj)`` frames (at
   least 2, `app.motion.time_warp.blend_length`), timed by mixing the two timings with
   weights ``1 - alpha`` and ``alpha`` (`app.motion.time_warp.space_time_warp`; its notes
   give steps 1-3 in full, and how extrapolation keeps the warp strictly increasing).
4. **Synthesis.** ``X_alpha(k) = (1 - alpha) X_i(p(n_alpha_k)) + alpha X_j(q(n_alpha_k))``,
   where ``X(t)`` at a fractional frame ``t`` is the linear interpolation of the two
   neighbouring frames (never the nearest frame).

Poses are sampled with `app.motion.resampling` (per-frame increment columns as rates, see
its notes). :func:`blend_motions` blends two motions in their joint charts
(`app.motion.charts`), so a joint near 180 degrees is not swung through the identity.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from app.motion import pose
from app.motion.charts import from_chart, joint_charts, to_chart
from app.motion.dtw import ssd_path
from app.motion.errors import ShapeError, SkeletonMismatch
from app.motion.resampling import _as_frames, _as_rate_columns, _sample_with_rates
from app.motion.skeleton import Motion
from app.motion.time_warp import _as_alpha, _as_path, _warp

__all__ = ["space_time_interpolate", "blend_motions"]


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
