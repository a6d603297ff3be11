"""One synthesized piece (sec. 7, step 4): the space-time interpolation of a fragment pair
in the database's joint charts, optionally resampled to its snippet's duration."""

from __future__ import annotations

import numpy as np

from app.motion.interpolation import space_time_interpolate
from app.motion.resampling import resample
from app.style.transfer.database import TransferDatabase

__all__ = ["blend_piece", "rate_columns"]


def rate_columns(J: int) -> slice:
    """Pose-array columns holding per-frame root increments (dx, dz, dyaw)."""
    return slice(3 * J + 1, 3 * J + 4)


def blend_piece(
    database: TransferDatabase, a: int, b: int, alpha: float, n_frames: int | None = None
) -> np.ndarray:
    """Pose array of the blend ``X^alpha`` of fragments ``a`` and ``b`` (joint columns in
    the database's charts), resampled to ``n_frames`` when given (root increments
    rescaled)."""
    J = database.motions[a].n_joints
    P = np.asarray(
        space_time_interpolate(
            database.poses[a],
            database.poses[b],
            alpha,
            path=database.path(a, b),
            rate_columns=rate_columns(J),
        ),
        dtype=np.float64,
    )
    if n_frames is None or P.shape[0] == n_frames:
        return P
    return np.asarray(resample(P, n_frames, rate_columns=rate_columns(J)), dtype=np.float64)
