import numpy as np
import pytest
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel

from app.motion.errors import ShapeError
from app.style.active import learning_curve, predictive_variance, propose_candidates
from app.style.features import build_z
from app.style.models import make_model

from .conftest import synthetic_blends


@pytest.fixture(scope="module")
def fitted(blends):
    C, E, pairs, alpha, Z, Y = blends
    return C, E, pairs, Z, Y, make_model("krr", endpoints=False).fit(Z, Y)


def test_variance_is_the_gp_posterior_of_the_krr_kernel(fitted):
    C, E, pairs, Z, Y, model = fitted
    Zq = build_z(C, E, pairs[:7], np.linspace(-0.25, 1.25, 7))
    var = predictive_variance(model, Zq)
    Xs = model.X_fit_
    for o in range(3):
        g, lam = model.gamma_[o], model.alpha_[o]
        d = model.dual_coef_[:, o]
        K = np.exp(-g * ((Xs[:, None] - Xs[None]) ** 2).sum(-1))
        s2 = d @ (K + lam * np.eye(len(Xs))) @ d / len(Xs)
        kern = ConstantKernel(s2, "fixed") * RBF(np.sqrt(0.5 / g), "fixed")
        gp = GaussianProcessRegressor(kern, alpha=lam * s2, optimizer=None)
        gp.fit(Xs, Y[:, o] - Y[:, o].mean())
        _, std = gp.predict(model.scale(Zq), return_std=True)
        np.testing.assert_allclose(var[:, o], std**2, rtol=1e-6, atol=1e-10)


def test_variance_is_low_at_data_and_high_far_away(fitted):
    C, E, pairs, Z, Y, model = fitted
    near = predictive_variance(model, Z[:10]).sum(1)
    far = predictive_variance(model, Z[:10] + 25.0).sum(1)
    assert np.all(far > 5 * near)


def test_propose_candidates_greedy_batch(fitted):
    C, E, pairs, Z, Y, model = fitted
    allowed = np.unique(pairs, axis=0)[:12]
    picks = propose_candidates(model, C, E, allowed, n=6, n_alpha=9)
    assert len(picks) == 6
    keys = {(p.i, p.j, round(p.alpha, 9)) for p in picks}
    assert len(keys) == 6
    grid = build_z(C, E, np.repeat(allowed, 9, axis=0), np.tile(np.linspace(-0.25, 1.25, 9), 12))
    assert picks[0].variance == pytest.approx(predictive_variance(model, grid).sum(1).max())
    assert all(a.variance >= b.variance - 1e-12 for a, b in zip(picks, picks[1:], strict=False))
    with pytest.raises(ShapeError, match="non-empty"):
        propose_candidates(model, C, E, np.zeros((0, 2), dtype=int))


def test_learning_curves_are_deterministic_and_improve():
    *_, Zp, Yp = synthetic_blends(n_blends=120, seed=5, blend_seed=1)
    *_, Zt, Yt = synthetic_blends(n_blends=80, seed=5, blend_seed=2)
    a = learning_curve(Zp, Yp, Zt, Yt, strategy="active", n_initial=10, step=20, n_max=70)
    b = learning_curve(Zp, Yp, Zt, Yt, strategy="active", n_initial=10, step=20, n_max=70)
    r = learning_curve(Zp, Yp, Zt, Yt, strategy="random", n_initial=10, step=20, n_max=70)
    assert a == b
    assert a["n_labels"] == r["n_labels"] == [10, 30, 50, 70]
    assert a["mse"][-1] < a["mse"][0] and r["mse"][-1] < r["mse"][0]
