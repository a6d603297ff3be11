"""Forward kinematics: local joint rotations and translations to world transforms.

A joint's world transform is its parent's world transform composed with its local one:
``R_w[j] = R_w[parent] @ R_local[j]`` and ``p_w[j] = p_w[parent] + R_w[parent] @ t_local[j]``,
where ``R_local`` comes from the motion's exponential maps and ``t_local`` is the
motion's local translation (position channels, else OFFSET). Vectorised over frames;
one Python step per joint.
"""

from __future__ import annotations

import numpy as np

from app.motion.errors import ShapeError
from app.motion.rotations import expmap_to_matrix
from app.motion.skeleton import Motion

__all__ = ["global_transforms", "forward_kinematics", "end_site_positions", "bone_lengths"]


def _check(motion) -> Motion:
    if not isinstance(motion, Motion):
        raise ShapeError(f"expected a Motion, got {type(motion).__name__}")
    return motion


def global_transforms(motion: Motion) -> tuple[np.ndarray, np.ndarray]:
    """World rotations and positions of every joint.

    Parameters
    ----------
    motion : Motion

    Returns
    -------
    R : (F, J, 3, 3) float64
        World rotation of each joint's frame.
    p : (F, J, 3) float64
        World position of each joint (file units).
    """
    motion = _check(motion)
    parents = motion.skeleton.parents
    R_local = expmap_to_matrix(motion.rotations)
    t_local = motion.translations
    R = np.empty_like(R_local)
    p = np.empty_like(t_local)
    for j, par in enumerate(parents):
        if par < 0:
            R[:, j] = R_local[:, j]
            p[:, j] = t_local[:, j]
        else:
            R[:, j] = R[:, par] @ R_local[:, j]
            p[:, j] = p[:, par] + np.einsum("fab,fb->fa", R[:, par], t_local[:, j])
    return R, p


def forward_kinematics(motion: Motion) -> np.ndarray:
    """World joint positions (F, J, 3) in file units."""
    return global_transforms(motion)[1]


def end_site_positions(motion: Motion) -> tuple[np.ndarray, np.ndarray]:
    """World positions of the End Sites.

    Returns
    -------
    positions : (F, E, 3) float64
        One column per joint that has an End Site, in joint order.
    owners : (E,) int64
        Index of the joint each End Site belongs to.
    """
    motion = _check(motion)
    owners = np.array(
        [j for j, joint in enumerate(motion.skeleton.joints) if joint.end_site is not None],
        dtype=np.int64,
    )
    R, p = global_transforms(motion)
    if owners.size == 0:
        return np.zeros((motion.n_frames, 0, 3)), owners
    offs = np.array([motion.skeleton.joints[j].end_site for j in owners])
    pos = p[:, owners] + np.einsum("feab,eb->fea", R[:, owners], offs)
    return pos, owners


def bone_lengths(positions: np.ndarray, parents) -> np.ndarray:
    """Distances (F, J) between each joint and its parent (0 for the root).

    Parameters
    ----------
    positions : (F, J, 3) world positions
    parents : (J,) parent indices, -1 for the root
    """
    p = np.asarray(positions, dtype=np.float64)
    par = np.asarray(parents, dtype=np.int64)
    if p.ndim != 3 or p.shape[2] != 3 or par.shape != (p.shape[1],):
        raise ShapeError(
            f"positions must be (F, J, 3) with J parents, got {p.shape} and {par.shape}"
        )
    safe = np.where(par < 0, np.arange(par.size), par)
    return np.linalg.norm(p - p[:, safe], axis=-1)
