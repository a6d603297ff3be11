"""Pose arrays: exact decode(encode(m)), invariance to global placement, layout."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from app.motion import bvh, pose
from app.motion.errors import MotionError, ShapeError, SkeletonMismatch
from app.motion.kinematics import forward_kinematics, global_transforms
from app.motion.rotations import expmap_to_matrix, matrix_to_expmap
from app.motion.skeleton import Joint, Motion, Skeleton

TURNING = [
    "dataset-1_dance-short_normal_001",  # spins: about 27 rad of heading change
    "dataset-1_walk-left_normal_001",
    "dataset-1_walk-right_happy_001",
    "dataset-1_walk_normal_002",  # joint_Root slides in Z
    "dataset-1_run_normal_001",  # joint_Root slides in Z
    "dataset-1_walk-back_angry_001",
    "dataset-1_bow_old_001",
]


@pytest.fixture(scope="module")
def takes(bandai_dir):
    return {name: bvh.parse((bandai_dir / f"{name}.bvh").read_text()) for name in TURNING}


def body_joints(m: Motion) -> list[int]:
    lay = pose.pose_layout(m.skeleton)
    return [j for j in range(m.n_joints) if j not in lay.folded]


def place_globally(m: Motion, yaw: float, shift) -> Motion:
    """The same motion turned by ``yaw`` about +Y and moved by ``shift``, at the root."""
    Ry = pose.yaw_matrix(yaw)
    rot = m.rotations.copy()
    tr = m.translations.copy()
    rot[:, 0] = matrix_to_expmap(Ry @ expmap_to_matrix(rot[:, 0]))
    tr[:, 0] = tr[:, 0] @ Ry.T + np.asarray(shift, dtype=float)
    return dataclasses.replace(m, rotations=rot, translations=tr)


def synthetic_walker(F: int = 60, seed: int = 0) -> Motion:
    """A 5-joint figure under a static top joint, walking a curve while bobbing."""
    six = ("Xposition", "Yposition", "Zposition", "Yrotation", "Xrotation", "Zrotation")
    rot3 = ("Zrotation", "Xrotation", "Yrotation")
    skel = Skeleton((
        Joint("top", -1, (0, 0, 0), six),
        Joint("hips", 0, (0, 90, 0), six),
        Joint("spine", 1, (0, 20, 0), rot3, (0, 10, 0)),
        Joint("leg_l", 1, (10, 0, 0), rot3, (0, -80, 0)),
        Joint("leg_r", 1, (-10, 0, 0), rot3, (0, -80, 0)),
    ))
    rng = np.random.default_rng(seed)
    t = np.arange(F) / 30
    rot = 0.3 * rng.normal(size=(F, 5, 3))
    rot[:, 0] = 0
    heading = 0.8 * t + 0.3 * np.sin(3 * t)
    tilt = 0.2 * np.sin(4 * t)
    Rh = pose.yaw_matrix(heading) @ expmap_to_matrix(np.stack([tilt, 0 * t, 0.1 * t], 1))
    rot[:, 1] = matrix_to_expmap(Rh)
    tr = np.broadcast_to(skel.offsets, (F, 5, 3)).copy()
    tr[:, 1] = np.stack([100 * np.sin(t), 90 + 3 * np.sin(8 * t), 100 * (1 - np.cos(t))], 1)
    tr[:, 0, 2] = 5 * t  # the top joint slides too, as in a few Bandai files
    return Motion(skel, 1 / 30, rot, tr)


def test_layout_of_bandai_like_and_plain_skeletons():
    m = synthetic_walker()
    lay = pose.pose_layout(m.skeleton)
    assert lay.body_root == 1 and lay.folded == (0,)
    assert lay.width == 3 * 5 + 4 == pose.encode(m).shape[1]
    assert lay.names[3:6] == ("hips.x", "hips.y", "hips.z")
    assert lay.names[-4:] == pose.ROOT_FEATURES
    assert lay.joint_slice(2) == slice(6, 9) and lay.root_columns == slice(15, 19)
    assert lay.height_column == 15 and lay.heading_column == 18
    assert lay.displacement_columns == slice(16, 18)
    plain = Skeleton((Joint("hips", -1, (0, 0, 0), ("Yrotation",)),
                      Joint("a", 0, (1, 0, 0)), Joint("b", 0, (-1, 0, 0))))
    assert pose.body_root(plain) == 0
    chain = Skeleton((Joint("a", -1, (0, 0, 0), ("Yrotation",)), Joint("b", 0, (1, 0, 0))))
    assert pose.body_root(chain) == 0 and pose.pose_layout(chain).folded == ()
    with pytest.raises(ShapeError):
        lay.joint_slice(5)


def test_synthetic_round_trip_and_columns():
    m = synthetic_walker()
    P = pose.encode(m)
    back = pose.decode(P, m)
    np.testing.assert_allclose(forward_kinematics(back)[:, 1:], forward_kinematics(m)[:, 1:],
                               atol=1e-9)
    lay = pose.pose_layout(m.skeleton)
    np.testing.assert_array_equal(P[:, 0:3], 0.0)  # folded joint
    np.testing.assert_allclose(P[:, lay.height_column], 90 + 3 * np.sin(8 * np.arange(60) / 30))
    # heading change per frame is the derivative of the heading we built in
    t = np.arange(60) / 30
    heading = 0.8 * t + 0.3 * np.sin(3 * t)
    np.testing.assert_allclose(P[1:, lay.heading_column], np.diff(heading), atol=1e-9)
    np.testing.assert_array_equal(P[0, lay.root_columns.start + 1:], P[1, lay.root_columns.start
                                                                        + 1:])
    # the de-headed body-root rotation has no twist about +Y left
    S = expmap_to_matrix(P[:, lay.joint_slice(1)])
    np.testing.assert_allclose(pose.heading_angles(S), 0.0, atol=1e-9)
    # other joints keep their local exponential maps
    np.testing.assert_array_equal(P[:, 6:15], m.rotations[:, 2:].reshape(60, 9))


def test_encode_invariant_to_global_yaw_and_horizontal_shift():
    m = synthetic_walker()
    P = pose.encode(m)
    for yaw, shift in [(0.7, (30, 0, -12)), (-2.9, (-500, 0, 1000)), (np.pi, (0, 0, 0))]:
        Q = pose.encode(place_globally(m, yaw, shift))
        np.testing.assert_allclose(Q, P, atol=1e-9)
    # a vertical shift moves only the height column
    Q = pose.encode(place_globally(m, 0.0, (0, 7.5, 0)))
    lay = pose.pose_layout(m.skeleton)
    np.testing.assert_allclose(Q[:, lay.height_column], P[:, lay.height_column] + 7.5)
    others = np.delete(np.arange(lay.width), lay.height_column)
    np.testing.assert_allclose(Q[:, others], P[:, others], atol=1e-9)


def test_decode_at_another_start_is_the_same_motion_placed_there():
    m = synthetic_walker()
    P = pose.encode(m)
    lay = pose.pose_layout(m.skeleton)
    R0, p0 = global_transforms(m.slice(0, 1))
    h0 = float(pose.heading_angles(R0[0, lay.body_root]))
    moved = pose.decode(P, m, start_position=(250.0, -40.0), start_heading=h0 + 1.1)
    # equal to the original turned by 1.1 rad about its start and shifted
    Ry = pose.yaw_matrix(1.1)
    start = p0[0, lay.body_root] * [1, 0, 1]
    expect = (forward_kinematics(m)[:, 1:] - start) @ Ry.T + [250.0, 0, -40.0]
    np.testing.assert_allclose(forward_kinematics(moved)[:, 1:], expect, atol=1e-9)
    again = pose.decode(P, m, start_position=(250.0, 3.0, -40.0), start_heading=h0 + 1.1)
    np.testing.assert_allclose(again.translations, moved.translations)
    with pytest.raises(ShapeError):
        pose.decode(P, m, start_position=(1.0,))


def test_decode_validates_input():
    m = synthetic_walker()
    P = pose.encode(m)
    with pytest.raises(SkeletonMismatch, match=r"\(n_frames, 19\)"):
        pose.decode(P[:, :-1], m)
    bad = P.copy()
    bad[3, 2] = np.nan
    with pytest.raises(ShapeError, match="frame 3"):
        pose.decode(bad, m)
    with pytest.raises(MotionError):
        pose.encode(P)  # type: ignore[arg-type]


def test_content_features_and_flattening():
    m = synthetic_walker()
    P = pose.encode(m)
    C = pose.content_features(P)
    np.testing.assert_array_equal(C, P[:, :15])
    w = np.array([0, 1, 4, 0.25, 1])
    Cw = pose.content_features(P, weights=w)
    d_plain = np.sum(w * np.sum((P[5, :15] - P[9, :15]).reshape(5, 3) ** 2, axis=1))
    assert np.sum((Cw[5] - Cw[9]) ** 2) == pytest.approx(d_plain)
    assert pose.content_features(np.stack([P, P])).shape == (2, 60, 15)
    with pytest.raises(ShapeError):
        pose.content_features(P, weights=[1, 2])
    with pytest.raises(ShapeError):
        pose.content_features(P, weights=-w)
    v = pose.flatten_pose(P)
    assert v.shape == (60 * 19,)
    np.testing.assert_array_equal(pose.unflatten_pose(v, 60), P)
    np.testing.assert_array_equal(pose.flatten_pose(P, columns="content"), C.reshape(-1))
    with pytest.raises(ShapeError):
        pose.flatten_pose(P, columns="everything")
    with pytest.raises(ShapeError):
        pose.unflatten_pose(v, 7)


def test_single_frame_motion():
    m = synthetic_walker().slice(10, 11)
    P = pose.encode(m)
    assert P.shape == (1, 19)
    np.testing.assert_array_equal(P[0, -3:], 0.0)
    np.testing.assert_allclose(forward_kinematics(pose.decode(P, m))[:, 1:],
                               forward_kinematics(m)[:, 1:], atol=1e-9)


@pytest.mark.realdata
@pytest.mark.parametrize("name", TURNING)
def test_decode_encode_reproduces_world_positions_on_real_takes(takes, name):
    m = takes[name]
    P = pose.encode(m)
    back = pose.decode(P, m)
    body = body_joints(m)
    assert m.skeleton.names[pose.pose_layout(m.skeleton).body_root] == "Hips"
    err = np.abs(forward_kinematics(back)[:, body] - forward_kinematics(m)[:, body]).max()
    assert err < 1e-6, f"{name}: max FK error {err:.3g} cm"
    # the written file reads back to the same world positions as well
    again = bvh.parse(bvh.dumps(back))
    np.testing.assert_allclose(forward_kinematics(again)[:, body],
                               forward_kinematics(m)[:, body], atol=1e-3)


@pytest.mark.realdata
def test_turning_take_really_turns_and_columns_are_continuous(takes):
    m = takes["dataset-1_dance-short_normal_001"]
    P = pose.encode(m)
    lay = pose.pose_layout(m.skeleton)
    total_turn = np.abs(np.sum(P[1:, lay.heading_column]))
    assert total_turn > 2 * np.pi  # the dance turns more than a full circle overall
    # exponential maps are continuous: no 2 pi or antipodal jumps between frames
    steps = np.linalg.norm(np.diff(P[:, :lay.width - 4].reshape(m.n_frames, -1, 3), axis=0),
                           axis=-1)
    assert steps.max() < 1.0
    assert np.all(np.abs(P[:, lay.heading_column]) < 0.5)


@pytest.mark.realdata
def test_real_take_encoding_invariant_to_placement(takes):
    m = takes["dataset-1_walk-left_normal_001"]
    P = pose.encode(m)
    Q = pose.encode(place_globally(m, 2.2, (120.0, 0.0, -75.0)))
    np.testing.assert_allclose(Q, P, atol=1e-8)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(-np.pi, np.pi), st.integers(1, 12))
def test_property_round_trip_and_invariance_for_random_motions(seed, yaw, F):
    rng = np.random.default_rng(seed)
    m = synthetic_walker(F=F, seed=seed)
    # arbitrary body-root orientations too, including upside down
    rot = m.rotations.copy()
    rot[:, 1] = rng.normal(scale=2.0, size=(F, 3))
    rot[:, 0] = rng.normal(scale=0.5, size=(F, 3))  # a moving top joint gets folded in
    m = dataclasses.replace(m, rotations=rot)
    P = pose.encode(m)
    assert np.all(np.isfinite(P))
    np.testing.assert_allclose(forward_kinematics(pose.decode(P, m))[:, 1:],
                               forward_kinematics(m)[:, 1:], atol=1e-8)
    shift = rng.normal(scale=100, size=3) * [1, 0, 1]
    np.testing.assert_allclose(pose.encode(place_globally(m, yaw, shift)), P, atol=1e-8)
