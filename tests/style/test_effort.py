import numpy as np
import pytest

from app.motion.errors import ShapeError
from app.style.effort import (
    DEFAULT_LOG_SCALE,
    DEFAULT_REF,
    ESTIMATE_SOURCE,
    EffortEstimator,
    body_joints,
    body_size,
    default_masses,
    end_effectors,
    kinematic_descriptors,
    motion_descriptors,
)
from tests.style.rigid import move_joint, move_positions, without_helper_root

# a 4-joint chain with two leaves: root(0) -> 1 -> 2 (leaf), root -> 3 (leaf)
PARENTS = np.array([-1, 0, 1, 0])


def _figure(fps=30.0, duration=2.0, speed=1.0, scale=1.0, drift=0.0):
    """Joint positions of a swinging figure, (F, 4, 3)."""
    t = np.arange(0.0, duration, 1.0 / fps)
    w = 2 * np.pi * speed
    root = np.stack([drift * t, 1.0 + 0.05 * np.sin(2 * w * t), 0 * t], 1)
    p1 = root + np.stack([0.3 * np.sin(w * t), 0.5 + 0 * t, 0 * t], 1)
    p2 = p1 + np.stack([0.3 * np.sin(w * t + 1.0), 0.4 + 0.1 * np.cos(3 * w * t), 0 * t], 1)
    p3 = root + np.stack([0 * t, -0.9 + 0 * t, 0.2 * np.sin(w * t)], 1)
    return scale * np.stack([root, p1, p2, p3], 1)


def test_invariant_to_body_size_and_frame_rate():
    d = kinematic_descriptors(_figure(), 30.0, PARENTS)
    np.testing.assert_allclose(kinematic_descriptors(_figure(scale=1.8), 30.0, PARENTS), d)
    d60 = kinematic_descriptors(_figure(fps=60.0), 60.0, PARENTS)
    np.testing.assert_allclose(d60, d, rtol=0.1)


def test_faster_motion_has_larger_descriptors_by_the_right_powers():
    # slow enough that the 0.25 s smoothing barely attenuates the motion
    d1 = kinematic_descriptors(_figure(fps=60, duration=8.0, speed=0.25), 60.0, PARENTS)
    d2 = kinematic_descriptors(_figure(fps=60, duration=4.0, speed=0.5), 60.0, PARENTS)
    np.testing.assert_allclose(d2 / d1, [8.0, 4.0, 4.0], rtol=0.1)  # jerk, energy, accel


def test_body_frame_removes_walking_speed():
    still = kinematic_descriptors(_figure(), 30.0, PARENTS)
    walking = kinematic_descriptors(_figure(drift=1.5), 30.0, PARENTS)
    np.testing.assert_allclose(walking, still, rtol=1e-9)
    raw = kinematic_descriptors(_figure(drift=1.5), 30.0, PARENTS, body_frame=False)
    assert raw[1] > 1.5 * still[1]  # without it, locomotion counts as kinetic energy


# the same figure under a static helper root at the origin (like Bandai's joint_Root):
# helper(0) -> root(1) -> 2 -> 3 (leaf), root -> 4 (leaf)
HELPER_PARENTS = np.array([-1, 0, 1, 2, 1])


def _with_helper(p):
    return np.concatenate([np.zeros((len(p), 1, 3)), p], axis=1)


def test_body_size_counts_only_bones_below_the_body_root():
    p = _figure()
    bones = 0.3**2 + 0.5**2, 0.3**2 + 0.4**2, 0.9**2 + 0.2**2  # upper bounds per bone
    size = body_size(p, PARENTS)
    assert 0 < size <= sum(np.sqrt(bones))
    far = _with_helper(move_positions(p, 0.0, [2000.0, 0.0, 0.0]))  # body 2 km from the helper
    assert body_size(far, HELPER_PARENTS) == pytest.approx(size, rel=1e-12)
    np.testing.assert_array_equal(body_joints(HELPER_PARENTS), [False, True, True, True, True])
    assert body_joints(PARENTS).all()
    chain = np.array([-1, 0, 1])  # unbranched: every bone counts
    p_chain = np.array([[[0, 0, 0], [0, 1, 0], [0, 3, 0]]] * 5, dtype=float)
    assert body_size(p_chain, chain) == pytest.approx(3.0) and body_joints(chain).all()


@pytest.mark.parametrize("degrees", [0.0, 37.0, -150.0])
def test_invariant_to_moving_and_turning_the_take(degrees):
    p = _figure(drift=0.8)
    d = kinematic_descriptors(p, 30.0, PARENTS)
    shift = [2000.0, 3.0, -1500.0]
    moved = kinematic_descriptors(move_positions(p, degrees, shift), 30.0, PARENTS)
    np.testing.assert_allclose(moved, d, rtol=1e-6)
    # under a static helper root
    helper = _with_helper(p)
    np.testing.assert_allclose(kinematic_descriptors(helper, 30.0, HELPER_PARENTS), d, rtol=1e-9)
    for joints in (slice(1, None), None):  # the body alone, the whole take
        moved = move_positions(helper, degrees, shift, joints=joints)
        np.testing.assert_allclose(
            kinematic_descriptors(moved, 30.0, HELPER_PARENTS), d, rtol=1e-6
        )


def test_helper_joints_carry_no_mass():
    helper = _with_helper(_figure(drift=1.5))
    d = kinematic_descriptors(helper, 30.0, HELPER_PARENTS, masses=[5.0, 1, 1, 1, 1])
    np.testing.assert_allclose(d, kinematic_descriptors(_figure(), 30.0, PARENTS), rtol=1e-9)


def test_helpers():
    np.testing.assert_array_equal(end_effectors(PARENTS), [2, 3])
    m = default_masses(["Hips", "Spine", "Head", "Hand_L", "joint_Root"])
    assert m.sum() == pytest.approx(1.0) and m[1] > m[3] and m[2] > m[3]


def test_estimator_default_is_monotone_and_bounded():
    est = EffortEstimator()
    assert est.source == ESTIMATE_SOURCE == "machine"
    base = np.array([1.7, 6e-4, 0.36])
    low, high = est.predict(base / 20)[0], est.predict(base * 20)[0]
    assert high[0] < low[0]  # more jerk: less free (bound) Flow
    assert high[1] > low[1] and high[2] > low[2]  # strong Weight, sudden Time
    assert np.all(np.abs(est.predict(base * 1e6)) <= 3.0)


def test_estimator_fit_recovers_an_expert_mapping():
    rng = np.random.default_rng(0)
    D = np.exp(rng.normal(size=(40, 3)))
    W = np.array([[-1.0, 0.2, 0.5], [0.1, 0.9, 0.0], [0.0, 0.3, 1.1]])
    E = np.clip(np.log(D) @ W.T + 0.3 + 0.05 * rng.normal(size=(40, 3)), -3, 3)
    est = EffortEstimator().fit(D, E)
    assert est.n_labels == 40
    err_fit = ((est.predict(D) - E) ** 2).mean()
    err_default = ((EffortEstimator().predict(D) - E) ** 2).mean()
    assert err_fit < 0.05 < err_default
    few = EffortEstimator().fit(D[:5], E[:5])  # too few labels: one descriptor per factor
    assert np.count_nonzero(few.coef) <= 3


def test_errors():
    with pytest.raises(ShapeError, match=r"\(F >= 4, J, 3\)"):
        kinematic_descriptors(np.zeros((3, 4, 3)), 30.0, PARENTS)
    with pytest.raises(ShapeError, match="fps"):
        kinematic_descriptors(_figure(), 0.0, PARENTS)
    with pytest.raises(ShapeError, match="positive finite"):
        EffortEstimator().predict([[1.0, -1.0, 1.0]])


@pytest.mark.realdata
def test_real_clips_rank_as_expected(bandai_dir):
    """A run has more energy and acceleration than a bow of the same performer."""
    from app.motion import bvh
    from app.style.effort import motion_descriptors

    run = motion_descriptors(bvh.parse((bandai_dir / "dataset-1_run_normal_001.bvh").read_text()))
    bow = motion_descriptors(bvh.parse((bandai_dir / "dataset-1_bow_normal_001.bvh").read_text()))
    assert run[1] > bow[1] and run[2] > bow[2]


@pytest.fixture(scope="module")
def walk(bandai_dir):
    from app.motion import bvh

    m = bvh.parse((bandai_dir / "dataset-1_walk_normal_001.bvh").read_text())
    return m.slice(0, 120)


@pytest.mark.realdata
@pytest.mark.parametrize("degrees", [37.0, -120.0])
def test_real_clip_moved_20_m_and_turned_keeps_its_descriptors(walk, degrees):
    """A Bandai walk (static ``joint_Root``, ``Hips`` carrying the translation) moved 20 m
    and turned: by its root channels, by its Hips channels (the body alone moves away from
    the helper root), and at the position level; and with the helper root removed."""
    from app.motion.kinematics import forward_kinematics

    assert walk.skeleton.names[:2] == ("joint_Root", "Hips")
    d = motion_descriptors(walk)
    e = EffortEstimator().predict(d)
    shift = [2000.0, 0.0, 1200.0]
    variants = {
        "root channels": motion_descriptors(move_joint(walk, 0, degrees, shift)),
        "hips channels": motion_descriptors(move_joint(walk, 1, degrees, shift)),
        "no helper root": motion_descriptors(without_helper_root(walk)),
        "hips root moved": motion_descriptors(
            move_joint(without_helper_root(walk), 0, degrees, shift)
        ),
    }
    sk = walk.skeleton
    p = forward_kinematics(walk)
    masses = default_masses(sk.names)
    for name, joints in (("all positions", None), ("body positions", slice(1, None))):
        variants[name] = kinematic_descriptors(
            move_positions(p, degrees, shift, joints), walk.fps, sk.parents, masses=masses
        )
    for name, dv in variants.items():
        np.testing.assert_allclose(dv, d, rtol=1e-6, err_msg=name)
        np.testing.assert_allclose(EffortEstimator().predict(dv), e, atol=1e-6, err_msg=name)


@pytest.mark.realdata
def test_default_map_constants_match_the_reference_corpus(bandai_dir):
    """DEFAULT_REF / DEFAULT_LOG_SCALE are the geometric means and log standard deviations
    of the 60 reference clips (walk, run, bow, bye, guide x 12 styles, first 4 s)."""
    from app.motion import bvh

    styles = (
        "normal", "happy", "sad", "angry", "proud", "not-confident",
        "masculinity", "feminine", "childish", "old", "tired", "active",
    )  # fmt: skip
    rows = []
    for content in ("walk", "run", "bow", "bye", "guide"):
        for style in styles:
            m = bvh.parse((bandai_dir / f"dataset-1_{content}_{style}_001.bvh").read_text())
            rows.append(motion_descriptors(m.slice(0, min(m.n_frames, int(round(4 * m.fps))))))
    X = np.log(np.array(rows))
    np.testing.assert_allclose(np.exp(X.mean(0)), DEFAULT_REF, rtol=0.05)
    np.testing.assert_allclose(X.std(0), DEFAULT_LOG_SCALE, rtol=0.05)
