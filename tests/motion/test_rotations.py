"""Rotation conversions: round trips for every order, near 180 degrees, gimbal lock."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

from app.motion import rotations as rot
from app.motion.errors import MotionError, ShapeError

ORDERS = rot.EULER_ORDERS
RNG = np.random.default_rng(1234)


def random_matrices(n: int, rng=RNG) -> np.ndarray:
    return Rotation.random(n, random_state=int(rng.integers(1 << 31))).as_matrix()


def near_pi_matrices(n: int, rng=RNG) -> np.ndarray:
    axes = rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.pi - 10.0 ** rng.uniform(-12, -1, size=n)
    angles[:3] = np.pi
    return Rotation.from_rotvec(axes * angles[:, None]).as_matrix()


def gimbal_angles(order: str, n: int, rng=RNG) -> np.ndarray:
    a = rng.uniform(-np.pi, np.pi, size=(n, 3))
    a[:, 1] = np.sign(rng.uniform(-1, 1, size=n)) * (np.pi / 2 - 10.0 ** rng.uniform(-14, -4, n))
    a[:4, 1] = [np.pi / 2, -np.pi / 2, np.pi / 2, -np.pi / 2]
    return a


@pytest.mark.parametrize("order", ORDERS)
def test_euler_matrix_matches_intrinsic_definition(order):
    a = RNG.uniform(-np.pi, np.pi, size=(50, 3))
    R = rot.euler_to_matrix(a, order)
    # intrinsic in written order: R = R_axis1 @ R_axis2 @ R_axis3 (scipy: upper-case)
    np.testing.assert_allclose(R, Rotation.from_euler(order, a).as_matrix(), atol=1e-12)
    ax = {"X": 0, "Y": 1, "Z": 2}
    expected = (
        rot.axis_angle_matrix(ax[order[0]], a[:, 0])
        @ rot.axis_angle_matrix(ax[order[1]], a[:, 1])
        @ rot.axis_angle_matrix(ax[order[2]], a[:, 2])
    )
    np.testing.assert_allclose(R, expected, atol=1e-12)


@pytest.mark.parametrize("order", ORDERS)
def test_matrix_euler_round_trip_random_near_pi_and_gimbal(order):
    R = np.concatenate([
        random_matrices(300),
        near_pi_matrices(100),
        rot.euler_to_matrix(gimbal_angles(order, 100), order),
    ])
    a = rot.matrix_to_euler(R, order)
    np.testing.assert_allclose(rot.euler_to_matrix(a, order), R, atol=1e-9)
    assert np.all(np.abs(a[:, 1]) <= np.pi / 2 + 1e-12)
    assert np.all(np.abs(a[:, [0, 2]]) <= np.pi + 1e-12)


@pytest.mark.parametrize("order", ORDERS)
def test_euler_angles_recovered_away_from_gimbal(order):
    a = RNG.uniform(-np.pi, np.pi, size=(200, 3))
    a[:, 1] = RNG.uniform(-1.5, 1.5, size=200)
    np.testing.assert_allclose(rot.matrix_to_euler(rot.euler_to_matrix(a, order), order), a,
                               atol=1e-10)


@pytest.mark.parametrize("order", ORDERS)
def test_degrees_flag(order):
    a = RNG.uniform(-180, 180, size=(20, 3))
    np.testing.assert_allclose(
        rot.euler_to_matrix(a, order, degrees=True), rot.euler_to_matrix(np.deg2rad(a), order)
    )
    back = rot.matrix_to_euler(rot.euler_to_matrix(a, order, degrees=True), order, degrees=True)
    np.testing.assert_allclose(rot.euler_to_matrix(back, order, degrees=True),
                               rot.euler_to_matrix(a, order, degrees=True), atol=1e-10)


@pytest.mark.parametrize("order", ORDERS)
def test_euler_expmap_exact_every_order(order):
    a = np.concatenate([
        RNG.uniform(-np.pi, np.pi, size=(200, 3)),
        gimbal_angles(order, 50),
        rot.matrix_to_euler(near_pi_matrices(50), order),  # rotations of almost 180 degrees
    ])
    e = rot.euler_to_expmap(a, order)
    np.testing.assert_allclose(rot.expmap_to_matrix(e), rot.euler_to_matrix(a, order),
                               atol=1e-12)
    back = rot.expmap_to_euler(e, order)
    np.testing.assert_allclose(rot.euler_to_matrix(back, order), rot.euler_to_matrix(a, order),
                               atol=1e-9)
    np.testing.assert_allclose(
        rot.quat_to_matrix(rot.euler_to_quat(a, order)), rot.euler_to_matrix(a, order), atol=1e-12
    )


def test_expmap_near_180_degrees_is_exact():
    R = near_pi_matrices(200)
    e = rot.matrix_to_expmap(R)
    ref = Rotation.from_matrix(R).as_rotvec()
    np.testing.assert_allclose(rot.expmap_to_matrix(e), R, atol=1e-12)
    # same rotation as the reference; at exactly pi either axis sign is right
    np.testing.assert_allclose(np.linalg.norm(e, axis=1), np.linalg.norm(ref, axis=1), atol=1e-9)
    assert np.all(np.linalg.norm(e, axis=1) <= np.pi + 1e-12)


def test_matrix_quat_expmap_against_scipy():
    R = random_matrices(500)
    q = rot.matrix_to_quat(R)
    ref = Rotation.from_matrix(R).as_quat(scalar_first=True)
    ref = np.where(ref[:, :1] < 0, -ref, ref)
    np.testing.assert_allclose(q, ref, atol=1e-12)
    np.testing.assert_allclose(rot.matrix_to_expmap(R), Rotation.from_matrix(R).as_rotvec(),
                               atol=1e-10)
    np.testing.assert_allclose(rot.quat_to_matrix(q), R, atol=1e-12)


def test_small_angles_are_exact():
    e = np.array([[0.0, 0.0, 0.0], [1e-15, 0, 0], [0, 3e-9, -1e-9], [1e-5, 2e-5, 0]])
    R = rot.expmap_to_matrix(e)
    np.testing.assert_allclose(R, Rotation.from_rotvec(e).as_matrix(), atol=1e-15)
    np.testing.assert_allclose(rot.matrix_to_expmap(R), e, atol=1e-15)
    np.testing.assert_allclose(rot.quat_to_expmap(rot.expmap_to_quat(e)), e, atol=1e-18)


def test_quaternion_algebra():
    q1 = rot.matrix_to_quat(random_matrices(50))
    q2 = rot.matrix_to_quat(random_matrices(50))
    R12 = rot.quat_to_matrix(rot.quat_multiply(q1, q2))
    np.testing.assert_allclose(R12, rot.quat_to_matrix(q1) @ rot.quat_to_matrix(q2), atol=1e-12)
    ident = rot.quat_multiply(q1, rot.quat_conjugate(q1))
    np.testing.assert_allclose(ident, np.tile([1.0, 0, 0, 0], (50, 1)), atol=1e-12)
    # a quaternion with w < 0 keeps its sign through quat_to_expmap (angle above pi)
    e = rot.quat_to_expmap(-q1)
    assert np.all(np.linalg.norm(e, axis=1) >= np.pi - 1e-12)
    np.testing.assert_allclose(rot.expmap_to_matrix(e), rot.quat_to_matrix(q1), atol=1e-12)


@pytest.mark.parametrize("order", ORDERS)
def test_batch_equals_loop(order):
    a = RNG.uniform(-np.pi, np.pi, size=(4, 5, 3))
    batch = rot.euler_to_matrix(a, order)
    loop = np.array([[rot.euler_to_matrix(a[i, j], order) for j in range(5)] for i in range(4)])
    np.testing.assert_array_equal(batch, loop)
    assert batch.shape == (4, 5, 3, 3)
    e = rot.matrix_to_expmap(batch)
    loop_e = np.array([[rot.matrix_to_expmap(batch[i, j]) for j in range(5)] for i in range(4)])
    np.testing.assert_allclose(e, loop_e, atol=1e-15)
    eul = rot.matrix_to_euler(batch, order)
    loop_eul = np.array([[rot.matrix_to_euler(batch[i, j], order) for j in range(5)]
                         for i in range(4)])
    np.testing.assert_allclose(eul, loop_eul, atol=1e-15)


def test_expmap_continuous_removes_flips_and_wraps():
    # a joint spinning 3.5 turns about a fixed axis, and one wobbling through 180 degrees
    t = np.linspace(0, 7 * np.pi, 400)
    axis = np.array([0.3, 0.9, -0.2])
    axis /= np.linalg.norm(axis)
    spin = axis * t[:, None]
    wob_angle = np.pi + 0.3 * np.sin(np.linspace(0, 6 * np.pi, 400))
    wob = np.array([1.0, 0, 0]) * wob_angle[:, None]
    truth = np.stack([spin, wob], axis=1)  # (F, 2, 3)
    canonical = rot.matrix_to_expmap(rot.expmap_to_matrix(truth))
    assert np.max(np.abs(np.diff(canonical, axis=0))) > 1.0  # canonical form jumps
    cont = rot.expmap_continuous(canonical)
    np.testing.assert_allclose(rot.expmap_to_matrix(cont), rot.expmap_to_matrix(truth),
                               atol=1e-12)
    assert np.max(np.linalg.norm(np.diff(cont, axis=0), axis=-1)) < 0.1
    np.testing.assert_allclose(cont, truth, atol=1e-9)  # frame 0 agrees, so all do


def test_expmap_continuous_through_identity_of_a_multi_turn():
    # after a full turn the rotation is the identity; the sequence must keep going at 2 pi
    t = np.linspace(0, 4 * np.pi, 9)  # contains 2 pi exactly: identity
    truth = np.stack([np.zeros_like(t), t, np.zeros_like(t)], axis=1)[:, None, :]
    canonical = rot.matrix_to_expmap(rot.expmap_to_matrix(truth))
    np.testing.assert_allclose(rot.expmap_continuous(canonical), truth, atol=1e-9)


def test_quat_continuous():
    q = rot.matrix_to_quat(rot.expmap_to_matrix(
        np.array([0, 0, 1.0]) * np.linspace(0, 3 * np.pi, 50)[:, None]))
    c = rot.quat_continuous(q)
    assert np.all(np.sum(c[1:] * c[:-1], axis=-1) > 0)
    np.testing.assert_allclose(rot.quat_to_matrix(c), rot.quat_to_matrix(q), atol=1e-12)


def test_input_validation():
    with pytest.raises(ShapeError, match="Euler order"):
        rot.euler_to_matrix(np.zeros(3), "XXY")
    with pytest.raises(ShapeError, match=r"\(\.\.\., 3, 3\)"):
        rot.matrix_to_quat(np.zeros((3, 4)))
    with pytest.raises(ShapeError, match=r"\(\.\.\., 3\)"):
        rot.expmap_to_quat(np.zeros((5, 4)))
    with pytest.raises(MotionError):
        rot.quat_normalize(np.zeros(4))
    with pytest.raises(ShapeError):
        rot.expmap_continuous(np.full((3, 3), np.nan))
    assert rot.check_order("zxy") == "ZXY"


finite = st.floats(-10.0, 10.0, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(arrays(np.float64, (3,), elements=finite), st.sampled_from(ORDERS))
def test_property_euler_matrix_round_trip(angles, order):
    R = rot.euler_to_matrix(angles, order)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(rot.euler_to_matrix(rot.matrix_to_euler(R, order), order), R,
                               atol=1e-9)


@settings(max_examples=200, deadline=None)
@given(arrays(np.float64, (3,), elements=st.floats(-20.0, 20.0, allow_nan=False)))
def test_property_expmap_matrix_round_trip(e):
    R = rot.expmap_to_matrix(e)
    back = rot.matrix_to_expmap(R)
    assert np.linalg.norm(back) <= np.pi + 1e-12
    np.testing.assert_allclose(rot.expmap_to_matrix(back), R, atol=1e-10)
    # the continuous choice relative to the original recovers the original exactly
    np.testing.assert_allclose(rot.expmap_continuous(np.stack([e, back]))[1], e, atol=1e-8)


@settings(max_examples=100, deadline=None)
@given(arrays(np.float64, (6, 3), elements=st.floats(-3.0, 3.0, allow_nan=False)))
def test_property_expmap_continuous_keeps_rotations(e):
    c = rot.expmap_continuous(e)
    np.testing.assert_allclose(rot.expmap_to_matrix(c), rot.expmap_to_matrix(e), atol=1e-10)
    np.testing.assert_array_equal(c[0], e[0])
    # each frame is at least as close to its predecessor as the input frame was
    d_in = np.linalg.norm(e[1:] - c[:-1], axis=-1)
    d_out = np.linalg.norm(c[1:] - c[:-1], axis=-1)
    assert np.all(d_out <= d_in + 1e-9)
