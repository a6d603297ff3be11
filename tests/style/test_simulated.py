import numpy as np
import pytest

from app.style.effort import kinematic_descriptors
from app.style.simulated import SimulatedAnnotator, simulated_effort


def test_ratings_are_deterministic_per_item_and_bounded():
    d = np.array([2.0, 1e-3, 0.5])
    a = SimulatedAnnotator(seed=3)
    r1 = a.rate_descriptors("blend0001", d)
    assert np.array_equal(r1, SimulatedAnnotator(seed=3).rate_descriptors("blend0001", d))
    assert not np.array_equal(r1, a.rate_descriptors("blend0002", d))  # noise per item
    assert not np.array_equal(r1, SimulatedAnnotator(seed=4).rate_descriptors("blend0001", d))
    assert np.all(np.abs(a.rate_descriptors("x", d * 1e6)) <= 3)
    quiet = SimulatedAnnotator(noise_std=0.0)
    np.testing.assert_allclose(quiet.rate_descriptors("x", d), simulated_effort(d)[0])


def test_bias_and_gain():
    d = np.array([2.0, 1e-3, 0.5])
    base = SimulatedAnnotator(noise_std=0.0).rate_descriptors("x", d)
    biased = SimulatedAnnotator(noise_std=0.0, bias=(0.5, 0.0, -0.5), gain=0.5)
    np.testing.assert_allclose(biased.rate_descriptors("x", d), 0.5 * base + [0.5, 0, -0.5])


@pytest.mark.realdata
def test_rating_does_not_change_when_the_clip_is_moved_or_turned(bandai_dir):
    """The simulated rater rates a Bandai clip the same after moving it 20 m and turning it
    37 degrees (its Hips channels: the body moves away from the static ``joint_Root``)."""
    from app.motion import bvh
    from app.motion.kinematics import forward_kinematics
    from tests.style.rigid import move_joint, move_positions

    clip = bvh.parse((bandai_dir / "dataset-1_bow_normal_001.bvh").read_text()).slice(0, 120)
    rater = SimulatedAnnotator(seed=1)
    base = rater.rate_motion("f1", clip)
    for joint in (0, 1):
        moved = move_joint(clip, joint, 37.0, [2000.0, 0.0, -300.0])
        np.testing.assert_allclose(rater.rate_motion("f1", moved), base, atol=1e-6)
    p = forward_kinematics(clip)
    parents = clip.skeleton.parents
    at_rest = rater.rate_descriptors("f1", kinematic_descriptors(p, clip.fps, parents))
    moved_p = move_positions(p, 37.0, [2000.0, 0.0, -300.0], joints=slice(1, None))
    moved = rater.rate_descriptors("f1", kinematic_descriptors(moved_p, clip.fps, parents))
    np.testing.assert_allclose(moved, at_rest, atol=1e-6)
