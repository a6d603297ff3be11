import numpy as np
import pytest

from app.motion.errors import ShapeError
from app.style.effort import (
    ESTIMATE_SOURCE,
    EffortEstimator,
    default_masses,
    end_effectors,
    kinematic_descriptors,
)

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
