import numpy as np
import pytest

from app.motion.errors import ShapeError
from app.style.experts import combine_labels, fit_calibration


def test_mean_of_several_labels():
    items, E, _ = combine_labels(
        ["a", "b", "a"], ["x", "x", "y"], [[1, 2, 3], [0, 0, 0], [3, 2, 1]]
    )
    assert items == ["a", "b"]
    np.testing.assert_allclose(E, [[2, 2, 2], [0, 0, 0]])
    with pytest.raises(ShapeError, match="same length"):
        combine_labels(["a"], [], [[0, 0, 0]])


def _panel(seed, offsets, gains, n_items=80, n_shared=25, noise=0.2):
    """Experts rate items; every item gets one or two experts, a shared set gets all."""
    rng = np.random.default_rng(seed)
    truth = rng.uniform(-2, 2, (n_items, 3))
    items, who, E = [], [], []
    for i in range(n_items):
        if i < n_shared:
            raters = range(len(offsets))
        else:
            raters = rng.choice(len(offsets), 1 + i % 2, replace=False)
        for a in raters:
            y = gains[a] * truth[i] + offsets[a] + noise * rng.normal(size=3)
            items.append(f"item{i}")
            who.append(f"expert{a}")
            E.append(np.clip(y, -3, 3))
    return truth, items, who, np.array(E)


def _mse(truth, items, E):
    idx = [int(i[4:]) for i in items]
    return float(((E - truth[idx]) ** 2).mean())


def test_calibration_helps_with_biased_experts():
    offsets = np.array([[0.8, -0.5, 0.3], [-0.8, 0.5, -0.3], [0.0, 0.0, 0.0]])
    gains = np.array([1.25, 0.8, 1.0])
    truth, items, who, E = _panel(0, offsets, gains)
    plain_items, plain, _ = combine_labels(items, who, E)
    cal_items, cal, calib = combine_labels(items, who, E, calibrate=True)
    assert _mse(truth, cal_items, cal) < 0.5 * _mse(truth, plain_items, plain)
    k = calib.annotators.index("expert0")
    np.testing.assert_allclose(calib.offset[k], offsets[0], atol=0.15)
    np.testing.assert_allclose(calib.scale[k], gains[0], rtol=0.1)


def test_calibration_does_little_harm_with_unbiased_experts():
    truth, items, who, E = _panel(1, np.zeros((3, 3)), np.ones(3))
    a = _mse(truth, *combine_labels(items, who, E)[:2])
    b = _mse(truth, *combine_labels(items, who, E, calibrate=True)[:2])
    assert b < 1.15 * a


def test_experts_without_shared_items_are_left_alone():
    cal = fit_calibration(["a", "b", "c"], ["x", "y", "z"], np.zeros((3, 3)))
    np.testing.assert_array_equal(cal.scale, np.ones((3, 3)))
    np.testing.assert_array_equal(cal.offset, np.zeros((3, 3)))
