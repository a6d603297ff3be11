"""Sampling a fragment at fractional frames, and resampling it to a length (paper sec. 5).

Frames are sampled linearly between their neighbours (never the nearest frame), as the
space-time interpolation (`app.motion.interpolation`) and the time normalisation of the
style features need.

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

from app.motion import pose
from app.motion.errors import ShapeError

__all__ = ["resample", "sample_frames", "flat_pose_vector", "summaries"]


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


def summaries(arrays: Sequence[np.ndarray], frames: int) -> np.ndarray:
    """Each (T, D) sequence linearly resampled to ``frames`` frames, flattened: (N, frames D):
    length-normalised summaries, which compare sequences of any lengths by their shape."""
    if not len(arrays):
        raise ShapeError("summaries of no sequences")
    D = np.asarray(arrays[0]).shape[1]
    out = np.empty((len(arrays), frames * D))
    u = np.linspace(0.0, 1.0, frames)
    for n, A in enumerate(arrays):
        A = np.asarray(A, dtype=np.float64)
        if A.ndim != 2 or A.shape[0] == 0 or A.shape[1] != D:
            raise ShapeError(f"sequence {n} must have shape (T >= 1, {D}), got {A.shape}")
        T = A.shape[0]
        t = u * (T - 1)
        k0 = np.minimum(np.floor(t).astype(np.int64), max(T - 2, 0))
        k1 = np.minimum(k0 + 1, T - 1)
        w = (t - k0)[:, None]
        out[n] = ((1.0 - w) * A[k0] + w * A[k1]).ravel()
    return out
