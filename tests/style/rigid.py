"""Rigid moves of whole takes for the invariance tests: a shift and a turn about y (up)."""

from __future__ import annotations

import dataclasses

import numpy as np

from app.motion.kinematics import global_transforms
from app.motion.rotations import axis_angle_matrix, expmap_to_matrix, matrix_to_expmap
from app.motion.skeleton import Joint, Motion, Skeleton


def yaw(degrees: float) -> np.ndarray:
    """(3, 3) rotation about the vertical y axis."""
    return axis_angle_matrix(1, np.deg2rad(degrees))


def move_positions(p, degrees: float, shift, joints=None) -> np.ndarray:
    """World positions (F, J, 3) turned about the y axis through the origin, then shifted;
    only ``joints`` (indices or a mask) when given, the others stay where they are."""
    out = np.array(p, dtype=np.float64)
    sel = slice(None) if joints is None else joints
    out[:, sel] = out[:, sel] @ yaw(degrees).T + np.asarray(shift, dtype=np.float64)
    return out


def move_joint(motion: Motion, joint: int, degrees: float, shift) -> Motion:
    """The motion with the local channels of ``joint`` turned and shifted: everything below
    it moves rigidly, what is above it stays (joint 0 moves the whole take)."""
    R = yaw(degrees)
    rot, tra = motion.rotations.copy(), motion.translations.copy()
    rot[:, joint] = matrix_to_expmap(R @ expmap_to_matrix(rot[:, joint]))
    tra[:, joint] = tra[:, joint] @ R.T + np.asarray(shift, dtype=np.float64)
    return dataclasses.replace(motion, rotations=rot, translations=tra)


def without_helper_root(motion: Motion) -> Motion:
    """The same motion with the root joint removed and its only child as the new root."""
    sk = motion.skeleton
    assert sk.children(0) == (1,), "the root must have exactly one child"
    R, p = global_transforms(motion)
    joints = [
        Joint(j.name, j.parent - 1 if j.parent > 0 else -1, j.offset, j.channels, j.end_site)
        for j in sk.joints[1:]
    ]
    rot, tra = motion.rotations[:, 1:].copy(), motion.translations[:, 1:].copy()
    rot[:, 0] = matrix_to_expmap(R[:, 1])
    tra[:, 0] = p[:, 1]
    return Motion(Skeleton(tuple(joints)), motion.frame_time, rot, tra)
