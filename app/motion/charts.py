"""Joint charts: every joint's rotations relative to a reference shared by the blended takes.

Exponential maps are locally linear, but only away from 180 degrees: a joint whose rest
rotation is near 180 degrees (Bandai's upper legs) has two far-apart exponential maps for
nearly the same rotation, and two takes may sit on different sides. Averaging those would
swing the leg through the identity. :func:`app.motion.interpolation.blend_motions`
therefore interpolates every joint in a *chart* centred on a reference rotation ``R_ref``
shared by both takes (the chordal mean of all their frames, :func:`joint_charts`):
``e_rel = log(R_ref^T R)``. The relative rotations are small, the sec. 5 formulas are
applied to them unchanged, and ``R = R_ref exp(e_rel)`` maps the result back. The chart is
symmetric in the two takes.
"""

from __future__ import annotations

import numpy as np

from app.motion import pose
from app.motion.errors import ShapeError
from app.motion.resampling import _as_frames
from app.motion.rotations import expmap_continuous, expmap_to_matrix, matrix_to_expmap

__all__ = ["joint_charts", "to_chart", "from_chart"]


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
