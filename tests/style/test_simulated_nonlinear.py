import numpy as np
import pytest

from app.style.simulated import label_items
from app.style.simulated_nonlinear import (
    NonlinearRater,
    nonlinear_descriptors,
    nonlinear_effort,
)


def _wave(n=90, fps=30.0, amp=0.3, freq=1.0):
    """A tiny 4-joint skeleton (root, body, two arms) waving its arms."""
    t = np.arange(n) / fps
    p = np.zeros((n, 4, 3))
    p[:, 1] = [0.0, 1.0, 0.0]
    p[:, 2] = [0.5, 1.5, 0.0]
    p[:, 3] = [-0.5, 1.5, 0.0]
    p[:, 2, 1] += amp * np.sin(2 * np.pi * freq * t)
    p[:, 3, 2] += amp * np.sin(2 * np.pi * freq * t) ** 3
    return p, fps, np.array([-1, 0, 1, 1])


def test_ratings_are_deterministic_per_item_bounded_and_retests_are_new_draws():
    p, fps, par = _wave()
    d = nonlinear_descriptors(p, fps, par)
    assert d.shape == (7,) and np.all(d > 0)
    a = NonlinearRater(seed=3)
    r1 = a.rate_descriptors("blend0001", d)
    assert np.array_equal(r1, NonlinearRater(seed=3).rate_descriptors("blend0001", d))
    assert not np.array_equal(r1, a.rate_descriptors("blend0002", d))
    assert not np.array_equal(r1, NonlinearRater(seed=4).rate_descriptors("blend0001", d))
    assert not np.array_equal(r1, a.retest("blend0001", d))
    assert np.all(np.abs(NonlinearRater(noise_std=5.0).rate_descriptors("x", d)) <= 3)
    quiet = NonlinearRater(noise_std=0.0)
    np.testing.assert_allclose(quiet.rate_descriptors("x", d), nonlinear_effort(d)[0])


def test_documented_effects():
    p, fps, par = _wave()
    base = nonlinear_effort(nonlinear_descriptors(p, fps, par))[0]
    faster = nonlinear_effort(nonlinear_descriptors(*_wave(freq=2.0)))[0]
    assert faster[2] > base[2]  # quicker arms: more sudden
    # saturation: a huge descriptor change moves the rating only up to the scale's end
    d = nonlinear_descriptors(p, fps, par)
    big = d.copy()
    big[[0, 5]] *= 1e6
    assert 2.99 < nonlinear_effort(big)[0, 1] <= 3.0
    # weight reads the peak energy and its contrast, not the mean
    assert nonlinear_effort(big)[0, 1] > base[1]


def test_moved_or_turned_positions_rate_the_same():
    p, fps, par = _wave()
    rater = NonlinearRater(seed=2)
    base = rater.rate_descriptors("i", nonlinear_descriptors(p, fps, par))
    from tests.style.rigid import move_positions

    for deg, shift in ((90.0, [20.0, 0.0, 0.0]), (37.0, [-3.0, 0.0, 20.0])):
        moved = move_positions(p, deg, shift)
        again = rater.rate_descriptors("i", nonlinear_descriptors(moved, fps, par))
        np.testing.assert_allclose(again, base, atol=1e-6)


@pytest.mark.realdata
def test_bandai_clip_moved_20_m_or_turned_90_degrees_rates_the_same(bandai_dir):
    from app.motion import bvh
    from tests.style.rigid import move_joint

    clip = bvh.parse((bandai_dir / "dataset-1_bow_normal_001.bvh").read_text()).slice(0, 120)
    rater = NonlinearRater(seed=1)
    base = rater.rate_motion("f1", clip)
    for joint in (0, 1):
        for deg, shift in (
            (90.0, [0.0, 0.0, 0.0]),
            (0.0, [2000.0, 0.0, 0.0]),
            (90.0, [2000.0, 0.0, -2000.0]),
        ):
            moved = move_joint(clip, joint, deg, shift)
            np.testing.assert_allclose(rater.rate_motion("f1", moved), base, atol=1e-6)
    rows = label_items(rater, {"f1": clip})
    np.testing.assert_allclose([rows[0].flow, rows[0].weight, rows[0].time], base)
    assert rows[0].annotator == "nonlinear"
