"""Two-bone leg IK and foot-skate clean-up."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from app.motion import bvh
from app.motion.errors import ShapeError, SkeletonMismatch
from app.motion.ik import (
    LegChain,
    _pin_targets,
    contact_phases,
    find_leg_chains,
    remove_foot_skating,
    solve_two_bone,
)
from app.motion.kinematics import forward_kinematics
from app.motion.skeleton import Joint, Motion, Skeleton


def test_solve_two_bone_reaches_targets_and_keeps_lengths():
    rng = np.random.default_rng(0)
    N = 200
    H = rng.normal(size=(N, 3))
    K = H + np.array([0.0, -40.0, 5.0]) + rng.normal(size=(N, 3))
    A = K + np.array([0.0, -38.0, -8.0]) + rng.normal(size=(N, 3))
    a = np.linalg.norm(K - H, axis=1)
    b = np.linalg.norm(A - K, axis=1)
    direction = rng.normal(size=(N, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    reach = rng.uniform(np.abs(a - b) + 1.0, a + b - 1.0)
    P = H + direction * reach[:, None]
    R_knee, R_hip = solve_two_bone(H, K, A, P)
    K_new = H + np.einsum("nab,nb->na", R_hip, K - H)
    A_new = K_new + np.einsum("nab,nb->na", R_hip @ R_knee, A - K)
    np.testing.assert_allclose(A_new, P, atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(K_new - H, axis=1), a, rtol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(A_new - K_new, axis=1), b, rtol=1e-9)


def test_solve_two_bone_unreachable_points_towards_target():
    H = np.zeros((1, 3))
    K = np.array([[0.0, -1.0, 0.1]])
    A = np.array([[0.0, -2.0, 0.0]])
    P = np.array([[0.0, -10.0, 0.0]])
    R_knee, R_hip = solve_two_bone(H, K, A, P)
    K_new = np.einsum("nab,nb->na", R_hip, K)
    A_new = K_new + np.einsum("nab,nb->na", R_hip @ R_knee, A - K)
    direction = A_new[0] / np.linalg.norm(A_new[0])
    np.testing.assert_allclose(direction, [0.0, -1.0, 0.0], atol=1e-6)
    assert np.linalg.norm(A_new) == pytest.approx(np.linalg.norm(K) + 1.0049, rel=1e-2)


def test_solve_two_bone_shape_error():
    with pytest.raises(ShapeError, match="same shape"):
        solve_two_bone(np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((3, 3)))


def test_contact_phases():
    assert contact_phases(np.array([0, 1, 1, 0, 1], bool)) == [(1, 3), (4, 5)]
    assert contact_phases(np.zeros(0, bool)) == []


@pytest.fixture(scope="module")
def walk(bandai_dir):
    text = (bandai_dir / "dataset-1_walk_normal_001.bvh").read_text()
    return bvh.parse(text).slice(0, 150)


@pytest.mark.realdata
def test_find_leg_chains_by_name(walk):
    legs = find_leg_chains(walk.skeleton)
    names = walk.skeleton.names
    assert [(leg.side, names[leg.hip], names[leg.knee], names[leg.ankle]) for leg in legs] == [
        ("L", "UpperLeg_L", "LowerLeg_L", "Foot_L"),
        ("R", "UpperLeg_R", "LowerLeg_R", "Foot_R"),
    ]


@pytest.mark.realdata
def test_find_leg_chains_structural_fallback(walk):
    renamed = Skeleton(
        tuple(dataclasses.replace(j, name=f"j{i}") for i, j in enumerate(walk.skeleton.joints))
    )
    by_name = {(leg.hip, leg.knee, leg.ankle) for leg in find_leg_chains(walk.skeleton)}
    found = {(leg.hip, leg.knee, leg.ankle) for leg in find_leg_chains(renamed)}
    assert found == by_name


def test_find_leg_chains_none_on_a_chain():
    joints = (
        Joint("a", -1, (0, 0, 0), ("Xrotation", "Yrotation", "Zrotation")),
        Joint("b", 0, (0, 1, 0), ("Xrotation", "Yrotation", "Zrotation")),
    )
    assert find_leg_chains(Skeleton(joints)) == []
    m = Motion(Skeleton(joints), 1 / 30, np.zeros((3, 2, 3)), np.zeros((3, 2, 3)))
    with pytest.raises(SkeletonMismatch, match="no hip-knee-ankle"):
        remove_foot_skating(m, np.zeros((3, 0), bool))


def sliding_walk(walk: Motion) -> tuple[Motion, dict[str, np.ndarray]]:
    """The walk with a drift added to the root: planted feet slide forward."""
    p = forward_kinematics(walk)
    legs = find_leg_chains(walk.skeleton)
    contacts = {}
    for leg in legs:
        foot = p[:, leg.ankle]
        speed = np.linalg.norm(np.diff(foot[:, [0, 2]], axis=0), axis=1) * walk.fps
        speed = np.concatenate([speed[:1], speed])
        low = foot[:, 1] < np.percentile(foot[:, 1], 40)
        contacts[walk.skeleton.names[leg.ankle]] = (speed < 30.0) & low
    b = walk.skeleton.index("Hips")
    trans = walk.translations.copy()
    # a side-to-side sway of the hips with small amplitude: feet skate, knees stay reachable
    trans[:, b, 0] += 3.0 * np.sin(np.arange(walk.n_frames) * 0.4)
    return dataclasses.replace(walk, translations=trans), contacts


def skating(motion: Motion, contacts: dict[str, np.ndarray]) -> float:
    p = forward_kinematics(motion)
    total, n = 0.0, 0
    for name, c in contacts.items():
        j = motion.skeleton.index(name)
        step = np.linalg.norm(np.diff(p[:, j, :], axis=0), axis=1)
        both = c[1:] & c[:-1]
        total += step[both].sum()
        n += both.sum()
    return total / max(n, 1)


@pytest.mark.realdata
def test_remove_foot_skating_pins_feet(walk):
    motion, contacts = sliding_walk(walk)
    assert all(c.sum() > 10 for c in contacts.values())
    before = skating(motion, contacts)
    fixed = remove_foot_skating(motion, contacts, blend_frames=4)
    after = skating(fixed, contacts)
    assert after < 0.2 * before
    # root untouched; joints far from contacts untouched
    np.testing.assert_array_equal(fixed.translations, motion.translations)
    head = motion.skeleton.index("Head")
    np.testing.assert_allclose(fixed.rotations[:, head], motion.rotations[:, head])
    # no pops: the largest per-frame joint speed does not grow much
    v0 = np.linalg.norm(np.diff(forward_kinematics(motion), axis=0), axis=-1).max()
    v1 = np.linalg.norm(np.diff(forward_kinematics(fixed), axis=0), axis=-1).max()
    assert v1 < 1.5 * v0
    # bone lengths kept
    p0, p1 = forward_kinematics(motion), forward_kinematics(fixed)
    for leg in find_leg_chains(motion.skeleton):
        for c, par in ((leg.knee, leg.hip), (leg.ankle, leg.knee)):
            np.testing.assert_allclose(
                np.linalg.norm(p1[:, c] - p1[:, par], axis=1),
                np.linalg.norm(p0[:, c] - p0[:, par], axis=1),
                rtol=1e-6,
            )


@pytest.mark.realdata
def test_remove_foot_skating_array_contacts_and_no_contacts(walk):
    legs = find_leg_chains(walk.skeleton)
    none = remove_foot_skating(walk, np.zeros((walk.n_frames, len(legs)), bool))
    np.testing.assert_allclose(none.rotations, walk.rotations)
    with pytest.raises(ShapeError, match="contacts"):
        remove_foot_skating(walk, np.zeros((walk.n_frames + 1, len(legs)), bool))
    with pytest.raises(SkeletonMismatch, match="Head"):
        remove_foot_skating(walk, {"Head": np.ones(walk.n_frames, bool)})
    with pytest.raises(SkeletonMismatch, match="no joint"):
        remove_foot_skating(walk, {"Nope": np.ones(walk.n_frames, bool)})
    toes = remove_foot_skating(walk, {"Toes_L": np.ones(walk.n_frames, bool)})
    assert isinstance(toes, Motion)
    bad_leg = LegChain("L", 0, 5, 9)
    with pytest.raises(SkeletonMismatch, match="parent chain"):
        remove_foot_skating(walk, np.zeros((walk.n_frames, 1), bool), legs=[bad_leg])


@pytest.mark.realdata
def test_close_contact_phases_do_not_pop(walk):
    """Two phases a few frames apart pin different spots; the switch is blended."""
    motion, _ = sliding_walk(walk)
    legs = find_leg_chains(motion.skeleton)
    contacts = np.zeros((motion.n_frames, len(legs)), bool)
    contacts[10:40, 0] = True
    contacts[43:80, 0] = True
    fixed = remove_foot_skating(motion, contacts, blend_frames=4)
    ankle = legs[0].ankle
    step0 = np.linalg.norm(np.diff(forward_kinematics(motion)[:, ankle], axis=0), axis=1)
    step1 = np.linalg.norm(np.diff(forward_kinematics(fixed)[:, ankle], axis=0), axis=1)
    p = forward_kinematics(motion)[:, ankle]
    jump = np.linalg.norm(p[10:40].mean(0) - p[43:80].mean(0))
    assert step1[36:48].max() < 0.3 * jump  # an abrupt switch moves about jump / 2 at once
    assert step1[12:38].max() < 0.2 * step0[12:38].max() + 1e-6


def _sliding_foot(F: int = 60) -> np.ndarray:
    """An ankle path sliding forward at 1 unit per frame, swinging up between contacts."""
    t = np.arange(F, dtype=float)
    return np.stack([t, 5.0 + 3.0 * np.sin(np.pi * t / 20.0) ** 2, np.zeros(F)], axis=1)


def test_carried_correction_spans_the_swing_without_returning_to_the_path():
    p = _sliding_foot()
    contact = np.zeros(len(p), bool)
    contact[5:15] = contact[35:45] = True
    faded, w_f = _pin_targets(p, contact, 4)
    carried, w_c = _pin_targets(p, contact, 4, carry=30)
    # inside the phases both pin the foot at the phase's mean
    for s, e in ((5, 15), (35, 45)):
        np.testing.assert_allclose(carried[s:e], np.broadcast_to(p[s:e].mean(0), (e - s, 3)))
        np.testing.assert_allclose(faded[s:e], carried[s:e])
    # fading lets go of the foot mid-swing; carrying turns one correction into the next
    assert np.all(w_f[20:30] == 0) and np.all(w_c[15:35] == 1)
    c = (carried - p)[14:36, 0]
    assert np.all(np.diff(c) >= -1e-12)  # from pin 1 (behind the foot) to pin 2 (ahead)
    # so the target's speed changes less: largest frame-to-frame change of the correction
    d_f = np.abs(np.diff((faded - p)[14:36, 0])).max()
    d_c = np.abs(np.diff((carried - p)[14:36, 0])).max()
    assert d_c < 0.5 * d_f
    # phases farther apart than ``carry`` still fade
    far, w_far = _pin_targets(p, contact, 4, carry=10)
    np.testing.assert_allclose(far, faded)


def test_a_carried_correction_holds_still_on_held_frames():
    p = _sliding_foot()
    contact = np.zeros(len(p), bool)
    contact[5:15] = contact[35:45] = True
    hold = np.zeros(len(p), bool)
    hold[15:20] = True  # the toes still touch after the heel lifts
    target, _ = _pin_targets(p, contact, 4, carry=30, hold=hold)
    correction = target - p
    np.testing.assert_allclose(correction[15:20], np.broadcast_to(correction[14], (5, 3)))
    assert np.abs(correction[34] - correction[20]).max() > 1.0  # it still changes later
    # a held foot keeps its own motion: the correction does not slide it
    free_target, _ = _pin_targets(p, contact, 4, carry=30)
    assert np.ptp((free_target - p)[15:20, 0]) > 0.1


@pytest.mark.realdata
def test_carrying_through_remove_foot_skating(walk):
    motion, _ = sliding_walk(walk)
    legs = find_leg_chains(motion.skeleton)
    contacts = np.zeros((motion.n_frames, len(legs)), bool)
    contacts[10:25, 0] = contacts[40:55, 0] = True
    with pytest.raises(ShapeError, match="carry_frames"):
        remove_foot_skating(motion, contacts, carry_frames=-1)
    faded = remove_foot_skating(motion, contacts)
    carried = remove_foot_skating(motion, contacts, carry_frames=30, hold=np.zeros_like(contacts))
    ankle = legs[0].ankle
    p0, pf, pc = (forward_kinematics(m)[:, ankle] for m in (motion, faded, carried))
    # inside the phases the same pins (where the leg reaches them)
    np.testing.assert_allclose(pc[10:25], pf[10:25], atol=1e-6)
    np.testing.assert_allclose(pc[40:55], pf[40:55], atol=1e-6)
    np.testing.assert_allclose(pc[12:23], np.broadcast_to(p0[10:25].mean(0), (11, 3)), atol=1e-6)
    # fading lets go of the foot mid-swing and hurries it back; carrying spreads the change
    assert np.linalg.norm(pf[31:35] - p0[31:35], axis=1).max() < 1e-6
    step_f = np.linalg.norm(np.diff(pf[23:42] - p0[23:42], axis=0), axis=1).max()
    step_c = np.linalg.norm(np.diff(pc[23:42] - p0[23:42], axis=0), axis=1).max()
    assert step_c < 0.6 * step_f


def test_soft_reach_eases_a_stretch_to_full_extension_but_keeps_a_straight_leg():
    hip = np.zeros((3, 3))
    knee = np.array([[0.0, -1.0, 0.3]] * 3)  # bones 1.044 and 0.949: a + b = 1.993
    ankle = np.array([[0.0, -1.9, 0.0]] * 3)  # own extension |ankle - hip| = 1.9
    # targets 1.95 (in the band), 3.0 (out of reach) and 1.5 (bending the knee more)
    target = np.array([[0.0, -1.95, 0.0], [0.0, -3.0, 0.0], [0.0, -1.5, 0.0]])
    a = np.linalg.norm(knee[0] - hip[0])
    b = np.linalg.norm(ankle[0] - knee[0])

    def reached(soft):
        R_knee, R_hip = solve_two_bone(hip, knee, ankle, target, soft=soft)
        v = np.einsum("nab,nb->na", R_knee, ankle - knee)
        return np.linalg.norm(knee + v - hip, axis=1)  # hip-ankle distance: R_hip keeps it

    hard, soft = reached(0.0), reached(0.1)
    assert hard[0] == pytest.approx(1.95) and soft[0] < 1.95 - 1e-3  # eased in the band
    assert 1.9 <= soft[0] and soft[1] <= hard[1] < a + b  # never shorter than the leg was
    assert soft[2] == pytest.approx(hard[2]) == pytest.approx(1.5)  # bending is untouched
    with pytest.raises(ShapeError, match="soft"):
        solve_two_bone(hip, knee, ankle, target, soft=-0.1)
