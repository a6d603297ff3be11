"""Target Effort over an input's time line: keyframes (linearly interpolated) or a per-frame
trajectory (averaged over each snippet)."""

from __future__ import annotations

import numpy as np

from app.motion.errors import ShapeError

__all__ = ["interpolate_keyframes", "snippet_targets"]


def interpolate_keyframes(keyframes, times) -> np.ndarray:
    """Effort targets at ``times`` (s) from keyframes ``[(time_s, (flow, weight, time)), ...]``.

    Linear interpolation between keyframes, constant before the first and after the last.

    Returns
    -------
    (n, 3) float64
    """
    try:
        kf = sorted(
            ((float(t), np.asarray(e, dtype=np.float64)) for t, e in keyframes), key=lambda x: x[0]
        )
    except (TypeError, ValueError) as exc:
        raise ShapeError(
            f"keyframes must be [(time_s, (flow, weight, time)), ...]: {exc}"
        ) from None
    if not kf:
        raise ShapeError("keyframes must not be empty")
    for t, e in kf:
        if not np.isfinite(t) or e.shape != (3,) or not np.isfinite(e).all():
            raise ShapeError(f"keyframe at {t} s must have a finite time and 3 finite values")
    ts = np.array([t for t, _ in kf])
    if np.any(np.diff(ts) <= 0):
        raise ShapeError("keyframe times must be distinct")
    es = np.stack([e for _, e in kf])
    x = np.atleast_1d(np.asarray(times, dtype=np.float64))
    return np.stack([np.interp(x, ts, es[:, f]) for f in range(3)], axis=1)


def snippet_targets(target, ranges, n_frames: int) -> np.ndarray:
    """One Effort target per snippet from ``target``: a (3,) target for every snippet, or a
    (n_frames, 3) trajectory over the input's frames averaged over each snippet's frames
    ``[start, end)`` of ``ranges``.

    Returns
    -------
    (len(ranges), 3) float64

    Raises
    ------
    ShapeError
        If ``target`` is neither 3 finite numbers nor a finite (n_frames, 3) array.
    """
    tgt = np.asarray(target, dtype=np.float64)
    if tgt.shape == (3,) and np.isfinite(tgt).all():
        return np.tile(tgt, (len(ranges), 1))
    if tgt.shape != (n_frames, 3) or not np.isfinite(tgt).all():
        raise ShapeError(
            "target must be 3 finite numbers (flow, weight, time) or a finite "
            f"(input frames, 3) = ({n_frames}, 3) trajectory, got shape {tgt.shape}"
        )
    return np.stack([tgt[a:b].mean(axis=0) for a, b in ranges])
