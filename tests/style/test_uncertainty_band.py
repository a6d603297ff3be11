"""The Figure 1 uncertainty band: kernel ridge's posterior sd along a pair's curve."""

from __future__ import annotations

import numpy as np
import pytest

from app.motion.errors import ShapeError
from app.style.active import has_predictive_variance, predictive_variance, uncertainty_band
from app.style.features import build_z
from app.style.models import make_model

from .conftest import synthetic_blends, true_effort

K = 3


def _trained_on_middle_alphas():
    """Kernel ridge trained only on alpha in [0.3, 0.7] (no endpoint rows), and its data."""
    C, E, pairs, _, _, _ = synthetic_blends(n_blends=1)
    rng = np.random.default_rng(3)
    pairs = np.array([rng.choice(len(C), 2, replace=False) for _ in range(90)])
    alpha = rng.uniform(0.3, 0.7, len(pairs))
    Z = build_z(C, E, pairs, alpha)
    Y = true_effort(Z, K) + 0.1 * rng.normal(size=(len(Z), 3))
    model = make_model("krr", endpoints=False).fit(Z, Y)
    return C, E, pairs, model


def test_band_is_wider_where_the_model_has_no_training_data():
    C, E, pairs, model = _trained_on_middle_alphas()
    alpha = np.linspace(-0.25, 1.25, 31)
    inside = (alpha >= 0.35) & (alpha <= 0.65)
    outside = (alpha <= 0.0) | (alpha >= 1.0)
    for pair in pairs[:5]:  # pairs the model was trained on
        Z = build_z(C, E, np.tile(pair, (len(alpha), 1)), alpha)
        band = uncertainty_band(model, Z)
        sd = band["sd"]
        assert sd.shape == (31, 3) and np.all(sd > 0)
        # every factor: the narrowest point outside the data is wider than the widest inside
        assert np.all(sd[outside].min(0) > 1.5 * sd[inside].max(0)), (pair, sd)
        np.testing.assert_allclose(band["upper"] - band["lower"], 4 * sd)
        np.testing.assert_allclose((band["upper"] + band["lower"]) / 2, model.predict(Z))
        np.testing.assert_allclose(sd**2, predictive_variance(model, Z))


def test_band_width_and_models_without_a_variance():
    C, E, pairs, model = _trained_on_middle_alphas()
    Z = build_z(C, E, pairs[:4], np.full(4, 0.5))
    one = uncertainty_band(model, Z, width_sd=1.0)
    np.testing.assert_allclose(one["upper"] - one["mean"], one["sd"])
    with pytest.raises(ShapeError, match="width_sd"):
        uncertainty_band(model, Z, width_sd=0.0)
    assert has_predictive_variance(model)
    assert not has_predictive_variance(make_model("krr"))  # not fitted
    _, _, _, _, Zs, Ys = synthetic_blends(n_blends=40)
    for kind in ("ridge", "svr", "linear"):
        assert not has_predictive_variance(make_model(kind).fit(Zs, Ys))
