"""Forward kinematics: known answers, a per-frame reference, constant bone lengths."""

from __future__ import annotations

import numpy as np
import pytest

from app.motion import bvh
from app.motion.errors import MotionError
from app.motion.kinematics import (
    bone_lengths,
    end_site_positions,
    forward_kinematics,
    global_transforms,
)
from app.motion.rotations import expmap_to_matrix
from app.motion.skeleton import Joint, Motion, Skeleton

SIX = ("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation")
ROT = ("Zrotation", "Xrotation", "Yrotation")


def chain_skeleton() -> Skeleton:
    return Skeleton((
        Joint("root", -1, (0, 0, 0), SIX),
        Joint("a", 0, (1, 0, 0), ROT),
        Joint("b", 1, (0, 2, 0), ROT, end_site=(0, 0, 3)),
        Joint("c", 0, (0, -1, 0), ROT),
    ))


def random_motion(F: int = 7, seed: int = 0) -> Motion:
    rng = np.random.default_rng(seed)
    skel = chain_skeleton()
    tr = np.broadcast_to(skel.offsets, (F, 4, 3)).copy()
    tr[:, 0] = rng.normal(size=(F, 3)) * 10
    return Motion(skel, 1 / 30, rng.normal(size=(F, 4, 3)), tr)


def test_known_answer():
    skel = chain_skeleton()
    rot = np.zeros((1, 4, 3))
    rot[0, 0] = [0, 0, np.pi / 2]  # root turned 90 degrees about +Z
    tr = skel.offsets[None].copy()
    tr[0, 0] = [1, 2, 3]
    p = forward_kinematics(Motion(skel, 0.1, rot, tr))
    np.testing.assert_allclose(p[0], [[1, 2, 3], [1, 3, 3], [-1, 3, 3], [2, 2, 3]], atol=1e-12)
    ends, owners = end_site_positions(Motion(skel, 0.1, rot, tr))
    assert owners.tolist() == [2]
    np.testing.assert_allclose(ends[0, 0], [-1, 3, 6], atol=1e-12)


def test_vectorised_equals_per_frame_reference():
    m = random_motion()
    R, p = global_transforms(m)
    Rl = expmap_to_matrix(m.rotations)
    for f in range(m.n_frames):
        for j, par in enumerate(m.skeleton.parents):
            if par < 0:
                Rw, pw = Rl[f, j], m.translations[f, j]
            else:
                Rw = R[f, par] @ Rl[f, j]
                pw = p[f, par] + R[f, par] @ m.translations[f, j]
            np.testing.assert_allclose(R[f, j], Rw, atol=1e-12)
            np.testing.assert_allclose(p[f, j], pw, atol=1e-12)
    assert R.shape == (7, 4, 3, 3) and p.shape == (7, 4, 3)


def test_bone_lengths_of_synthetic_motion_are_the_offsets():
    m = random_motion(F=20)
    L = bone_lengths(forward_kinematics(m), m.skeleton.parents)
    np.testing.assert_allclose(L[:, 1:], np.tile([1.0, 2.0, 1.0], (20, 1)), atol=1e-12)
    np.testing.assert_array_equal(L[:, 0], 0.0)


def test_input_validation():
    with pytest.raises(MotionError):
        forward_kinematics(np.zeros((3, 4, 3)))  # type: ignore[arg-type]
    with pytest.raises(MotionError):
        bone_lengths(np.zeros((3, 4, 3)), [-1, 0])


@pytest.mark.realdata
def test_bone_lengths_constant_over_time_on_real_files(bandai_dir):
    files = sorted(bandai_dir.glob("*.bvh"))[::6]
    assert len(files) >= 25
    for path in files:
        m = bvh.parse(path.read_text())
        L = bone_lengths(forward_kinematics(m), m.skeleton.parents)
        # joints whose local translation is animated (Hips carries the body, joint_Root a
        # slide in a few files) have no fixed bone; every other bone must be rigid
        rigid = np.ptp(m.translations, axis=0).max(axis=1) < 1e-9
        rigid[0] = False
        assert rigid.sum() == 20, path.name
        np.testing.assert_allclose(L[:, rigid], np.broadcast_to(L[0, rigid], L[:, rigid].shape),
                                   atol=1e-9, err_msg=path.name)
        ends, owners = end_site_positions(m)
        assert ends.shape == (m.n_frames, 5, 3)
        for e, j in enumerate(owners):
            d = np.linalg.norm(ends[:, e] - forward_kinematics(m)[:, j], axis=-1)
            np.testing.assert_allclose(d, np.linalg.norm(m.skeleton.joints[j].end_site),
                                       atol=1e-9)


@pytest.mark.realdata
def test_bandai_figure_is_upright_and_human_sized(bandai_dir):
    m = bvh.parse((bandai_dir / "dataset-1_walk_normal_001.bvh").read_text())
    p = forward_kinematics(m)
    names = m.skeleton.names
    head = p[:, names.index("Head"), 1]
    toes = p[:, [names.index("Toes_L"), names.index("Toes_R")], 1]
    assert 120 < np.median(head) < 190  # cm, +Y up (the head joint is its base)
    assert np.min(toes) > -5 and np.median(toes) < 15
