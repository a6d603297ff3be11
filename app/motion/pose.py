"""The pose array used for content matching (DTW), blending and learning.

Layout of a pose array ``P`` of shape (F, D), ``D = 3*J + 4`` (see :func:`pose_layout`):

- columns ``[3*j : 3*j+3]`` for joint ``j``: the joint's local exponential map (radians),
  continuous over time, except
  * the **body root** (see :func:`body_root`): its *world* rotation with the heading
    (rotation about +Y) removed, ``S = R_y(-h) @ R_world``;
  * joints above the body root (static helpers such as Bandai's ``joint_Root``): zeros.
    Their transforms are folded into the body root, whose world transform is used.
- column ``3J + 0``: body-root height, the absolute world Y (file units);
- columns ``3J + 1, 3J + 2``: horizontal displacement (dx, dz) of the body root from
  the previous frame, expressed in the previous frame's heading frame (file units per
  frame);
- column ``3J + 3``: heading change from the previous frame, radians per frame, wrapped
  to (-pi, pi].

Row 0 has no previous frame: its displacement and heading change copy row 1 (0 for a
one-frame motion) so the columns stay smooth for resampling and blending;
:func:`decode` ignores them. The heading ``h`` is the swing-twist twist angle of the body
root's world rotation about +Y, ``h = 2*atan2(q_y, q_w)``; it needs no knowledge of which
local axis points forward, and is undefined only when the root is turned upside down
(swing of 180 degrees).

The encoding is invariant to a global horizontal translation and a global rotation about
+Y of the input, so takes that start at different places or walk in different directions
can be compared and blended. :func:`decode` integrates displacement and heading back.

Body root
---------
Walking down from the skeleton root while a joint has exactly one child, the first
joint with two or more children (the hips of a humanoid; for Bandai ``Hips`` below the
static ``joint_Root``). A skeleton that is a single chain uses its root.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.motion.errors import ShapeError, SkeletonMismatch
from app.motion.kinematics import global_transforms
from app.motion.rotations import (
    expmap_continuous,
    expmap_to_matrix,
    matrix_to_expmap,
    matrix_to_quat,
)
from app.motion.skeleton import Motion, Skeleton

__all__ = [
    "ROOT_FEATURES",
    "ROOT_HEIGHT",
    "ROOT_DX",
    "ROOT_DZ",
    "ROOT_DYAW",
    "PoseLayout",
    "pose_layout",
    "body_root",
    "heading_angles",
    "yaw_matrix",
    "encode",
    "decode",
    "content_features",
    "flatten_pose",
    "unflatten_pose",
]

ROOT_FEATURES = ("root_height", "root_dx", "root_dz", "root_dyaw")
# offsets of the root features after the 3J joint columns
ROOT_HEIGHT, ROOT_DX, ROOT_DZ, ROOT_DYAW = range(4)


@dataclass(frozen=True)
class PoseLayout:
    """Column layout of the pose array for one skeleton.

    Attributes
    ----------
    n_joints : int
    body_root : int
        Index of the body-root joint.
    folded : tuple of int
        Joints above the body root (their columns are zero).
    width : int
        ``D = 3 * n_joints + 4``.
    joint_columns : slice
        ``slice(0, 3J)``, the joint exponential maps (what DTW compares).
    root_columns : slice
        ``slice(3J, 3J + 4)``: height, dx, dz, dyaw.
    names : tuple of str
        One name per column, e.g. ``"Hips.x"``, ..., ``"root_dyaw"``.
    """

    n_joints: int
    body_root: int
    folded: tuple[int, ...]
    width: int
    joint_columns: slice
    root_columns: slice
    names: tuple[str, ...]

    def joint_slice(self, j: int) -> slice:
        """Columns of joint ``j``'s exponential map."""
        if not 0 <= j < self.n_joints:
            raise ShapeError(f"joint index {j} out of range for {self.n_joints} joints")
        return slice(3 * j, 3 * j + 3)

    @property
    def height_column(self) -> int:
        return 3 * self.n_joints + ROOT_HEIGHT

    @property
    def displacement_columns(self) -> slice:
        return slice(3 * self.n_joints + ROOT_DX, 3 * self.n_joints + ROOT_DZ + 1)

    @property
    def heading_column(self) -> int:
        return 3 * self.n_joints + ROOT_DYAW


def body_root(skeleton: Skeleton) -> int:
    """Index of the body root (see the module notes)."""
    j = 0
    while True:
        kids = skeleton.children(j)
        if len(kids) == 1:
            j = kids[0]
            continue
        return j if len(kids) >= 2 else 0


def pose_layout(skeleton: Skeleton) -> PoseLayout:
    """The :class:`PoseLayout` of pose arrays for ``skeleton``."""
    if not isinstance(skeleton, Skeleton):
        raise ShapeError(f"expected a Skeleton, got {type(skeleton).__name__}")
    J = skeleton.n_joints
    b = body_root(skeleton)
    folded = []
    k = skeleton.parents[b]
    while k >= 0:
        folded.append(int(k))
        k = skeleton.parents[k]
    names = [f"{n}.{a}" for n in skeleton.names for a in "xyz"] + list(ROOT_FEATURES)
    return PoseLayout(
        n_joints=J,
        body_root=b,
        folded=tuple(sorted(folded)),
        width=3 * J + 4,
        joint_columns=slice(0, 3 * J),
        root_columns=slice(3 * J, 3 * J + 4),
        names=tuple(names),
    )


def yaw_matrix(h) -> np.ndarray:
    """Rotations (..., 3, 3) by ``h`` radians about +Y."""
    h = np.asarray(h, dtype=np.float64)
    c, s = np.cos(h), np.sin(h)
    R = np.zeros(h.shape + (3, 3))
    R[..., 0, 0] = c
    R[..., 0, 2] = s
    R[..., 1, 1] = 1.0
    R[..., 2, 0] = -s
    R[..., 2, 2] = c
    return R


def heading_angles(R) -> np.ndarray:
    """Heading (twist about +Y, radians, in (-pi, pi]) of rotations (..., 3, 3).

    ``R = R_y(h) @ S`` with ``S`` free of any twist about +Y (swing-twist decomposition).
    """
    q = matrix_to_quat(R)
    return 2.0 * np.arctan2(q[..., 2], q[..., 0])


def _wrap(a: np.ndarray) -> np.ndarray:
    """Angles wrapped to (-pi, pi]."""
    return np.pi - np.mod(np.pi - a, 2.0 * np.pi)


def _rotate_y(h: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors v (..., 3) by h (...) radians about +Y."""
    c, s = np.cos(h), np.sin(h)
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    return np.stack([c * x + s * z, y, -s * x + c * z], axis=-1)


def _body_root_world(motion: Motion, layout: PoseLayout) -> tuple[np.ndarray, np.ndarray]:
    R, p = global_transforms(motion)
    return R[:, layout.body_root], p[:, layout.body_root]


def encode(motion: Motion) -> np.ndarray:
    """Pose array (F, 3J + 4) of a motion; see the module notes for the columns.

    Parameters
    ----------
    motion : Motion

    Returns
    -------
    (F, D) float64
    """
    if not isinstance(motion, Motion):
        raise ShapeError(f"encode needs a Motion, got {type(motion).__name__}")
    layout = pose_layout(motion.skeleton)
    F, J = motion.n_frames, motion.n_joints
    b = layout.body_root
    Rb, pb = _body_root_world(motion, layout)
    h = heading_angles(Rb)  # (F,)
    S = yaw_matrix(-h) @ Rb
    P = np.zeros((F, layout.width))
    joints = motion.rotations.copy()
    joints[:, list(layout.folded)] = 0.0
    joints[:, b] = expmap_continuous(matrix_to_expmap(S))
    P[:, : 3 * J] = joints.reshape(F, 3 * J)
    root = P[:, 3 * J :]
    root[:, ROOT_HEIGHT] = pb[:, 1]
    if F > 1:
        step = pb[1:] - pb[:-1]
        local = _rotate_y(-h[:-1], step)
        root[1:, ROOT_DX] = local[:, 0]
        root[1:, ROOT_DZ] = local[:, 2]
        root[1:, ROOT_DYAW] = _wrap(h[1:] - h[:-1])
        root[0, ROOT_DX:] = root[1, ROOT_DX:]
    return P


def _check_pose(P, layout: PoseLayout) -> np.ndarray:
    arr = np.asarray(P, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != layout.width or arr.shape[0] < 1:
        raise SkeletonMismatch(
            f"pose array must have shape (n_frames, {layout.width}) for a "
            f"{layout.n_joints}-joint skeleton, got {np.shape(P)}"
        )
    if not np.all(np.isfinite(arr)):
        f = int(np.argwhere(~np.isfinite(arr))[0, 0])
        raise ShapeError(f"pose array has a non-finite value at frame {f}")
    return arr


def decode(
    P,
    like: Motion,
    *,
    start_position=None,
    start_heading: float | None = None,
) -> Motion:
    """Rebuild a motion on ``like``'s skeleton from a pose array.

    Parameters
    ----------
    P : (F, 3J + 4) array_like
        Pose array as produced by :func:`encode` (or a blend of such arrays).
    like : Motion
        Supplies the skeleton, frame time, the local translations of every joint other
        than the body root (taken from its first frame; the pose array does not carry
        them) and the default start.
    start_position : (2,) (x, z) or (3,) (x, y, z) array_like, optional
        World horizontal position of the body root at frame 0 (a given y is ignored: the
        height comes from ``P``). Default: ``like``'s first frame.
    start_heading : float, optional
        Heading (radians about +Y) of the body root at frame 0. Default: ``like``'s first
        frame.

    Returns
    -------
    Motion
        Joints above the body root get identity rotations and ``like``'s first-frame
        translations; the body root carries the whole root motion.
    """
    if not isinstance(like, Motion):
        raise ShapeError(f"decode needs a Motion as `like`, got {type(like).__name__}")
    layout = pose_layout(like.skeleton)
    P = _check_pose(P, layout)
    F, J, b = P.shape[0], layout.n_joints, layout.body_root
    if start_position is None or start_heading is None:
        R0, p0 = _body_root_world(like.slice(0, 1), layout)
    if start_position is None:
        x0, z0 = p0[0, 0], p0[0, 2]
    else:
        sp = np.asarray(start_position, dtype=np.float64)
        if sp.shape not in ((2,), (3,)) or not np.all(np.isfinite(sp)):
            raise ShapeError(f"start_position must be finite (x, z) or (x, y, z), got {sp}")
        x0, z0 = (sp[0], sp[1]) if sp.shape == (2,) else (sp[0], sp[2])
    h0 = float(heading_angles(R0[0])) if start_heading is None else float(start_heading)
    if not np.isfinite(h0):
        raise ShapeError(f"start_heading must be finite, got {start_heading}")

    root = P[:, 3 * J :]
    h = np.empty(F)
    h[0] = h0
    h[1:] = h0 + np.cumsum(root[1:, ROOT_DYAW])
    pos = np.empty((F, 3))
    pos[0] = (x0, 0.0, z0)
    if F > 1:
        local = np.zeros((F - 1, 3))
        local[:, 0] = root[1:, ROOT_DX]
        local[:, 2] = root[1:, ROOT_DZ]
        pos[1:] = pos[0] + np.cumsum(_rotate_y(h[:-1], local), axis=0)
    pos[:, 1] = root[:, ROOT_HEIGHT]

    rot = P[:, : 3 * J].reshape(F, J, 3).copy()
    trans = np.broadcast_to(like.translations[0], (F, J, 3)).copy()
    folded = list(layout.folded)
    rot[:, folded] = 0.0
    # with identity rotations above it, the body root's parent frame is a translation by
    # the sum of the folded joints' translations
    shift = like.translations[0, folded].sum(axis=0) if folded else np.zeros(3)
    Rb = yaw_matrix(h) @ expmap_to_matrix(rot[:, b])
    rot[:, b] = expmap_continuous(matrix_to_expmap(Rb))
    trans[:, b] = pos - shift
    return Motion(like.skeleton, like.frame_time, rot, trans)


def _joint_weights(weights, J: int) -> np.ndarray:
    if weights is None:
        return np.ones(J)
    w = np.asarray(weights, dtype=np.float64)
    if w.shape != (J,) or not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ShapeError(f"weights must be {J} finite non-negative numbers, got shape {w.shape}")
    return w


def content_features(P, weights=None) -> np.ndarray:
    """The columns DTW compares: joint exponential maps, (..., F, 3J).

    Parameters
    ----------
    P : (..., F, 3J + 4) array_like
        Pose arrays.
    weights : (J,) array_like, optional
        Non-negative per-joint weights; each joint's three columns are multiplied by
        ``sqrt(w_j)`` so a squared Euclidean distance between rows is
        ``sum_j w_j * |e_j - e'_j|^2``. Default: all joints weigh 1 (equal weighting;
        the folded joints above the body root are zero columns and add nothing).

    Returns
    -------
    (..., F, 3J) float64
    """
    arr = np.asarray(P, dtype=np.float64)
    if arr.ndim < 2 or arr.shape[-1] < 7 or (arr.shape[-1] - 4) % 3:
        raise ShapeError(f"pose array must have shape (..., F, 3J + 4), got {arr.shape}")
    J = (arr.shape[-1] - 4) // 3
    w = _joint_weights(weights, J)
    feats = arr[..., : 3 * J]
    if weights is None:
        return feats.copy()
    return feats * np.repeat(np.sqrt(w), 3)


def flatten_pose(P, *, columns: str = "all") -> np.ndarray:
    """Flatten a pose array (F, D) into one vector (F * D',), frame-major.

    ``columns="all"`` keeps every column, ``"content"`` keeps only the joint exponential
    maps (``D' = 3J``). Resample fragments to a common length first (the interpolation
    module's ``resample``) so vectors of different takes line up.
    """
    arr = np.asarray(P, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] < 7 or (arr.shape[1] - 4) % 3:
        raise ShapeError(f"pose array must have shape (F, 3J + 4), got {arr.shape}")
    if columns == "all":
        return arr.reshape(-1).copy()
    if columns == "content":
        return np.ascontiguousarray(arr[:, : arr.shape[1] - 4]).reshape(-1)
    raise ShapeError(f"columns must be 'all' or 'content', got {columns!r}")


def unflatten_pose(v, n_frames: int) -> np.ndarray:
    """Inverse of :func:`flatten_pose`: a vector (F * D',) back to (F, D')."""
    arr = np.asarray(v, dtype=np.float64)
    if arr.ndim != 1 or n_frames < 1 or arr.size % n_frames:
        raise ShapeError(f"cannot split a vector of shape {arr.shape} into {n_frames} frames")
    return arr.reshape(n_frames, -1).copy()
