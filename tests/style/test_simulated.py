import numpy as np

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
