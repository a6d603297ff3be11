import numpy as np
import pytest
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel

from app.motion.errors import ShapeError
from app.style.active import (
    information_order,
    information_scores,
    learning_curve,
    predictive_variance,
    propose_candidates,
)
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


def _posterior_cov(model, X_train, P, o):
    """Posterior covariance (kernel units) of rows P given noisy labels at X_train (scaled)."""
    g, lam = model.gamma_[o], model.alpha_[o]

    def k(A, B):
        return np.exp(-g * ((A[:, None] - B[None]) ** 2).sum(-1))

    Kr = k(X_train, X_train) + lam * np.eye(len(X_train))
    return k(P, P) - k(P, X_train) @ np.linalg.solve(Kr, k(X_train, P))


def _amplitude(model, o):
    Xs, d = model.X_fit_, model.dual_coef_[:, o]
    K = np.exp(-model.gamma_[o] * ((Xs[:, None] - Xs[None]) ** 2).sum(-1))
    return d @ (K + model.alpha_[o] * np.eye(len(Xs))) @ d / len(Xs)


def test_variance_reduction_is_the_drop_of_the_mean_posterior_variance(fitted):
    """Each gain, before and after a greedy pick, is what adding that label to the GP does
    to the mean posterior variance over the candidates (computed here from scratch)."""
    C, E, pairs, Z, Y, model = fitted
    Zq = build_z(C, E, pairs[:25], np.linspace(-0.25, 1.25, 25))
    P = model.scale(Zq)
    before = information_order(model, Zq, 0)[2]
    picks, gains, after = information_order(model, Zq, 2)
    for o in range(3):
        s2 = _amplitude(model, o)
        base = np.diag(_posterior_cov(model, model.X_fit_, P, o)).mean()
        for x in (0, 7, picks[0]):
            with_x = np.vstack([model.X_fit_, P[x : x + 1]])
            drop = base - np.diag(_posterior_cov(model, with_x, P, o)).mean()
            assert before[x, o] == pytest.approx(s2 * drop, rel=1e-6)
        # the second pick's gain is conditioned on the first one
        with_first = np.vstack([model.X_fit_, P[picks[0] : picks[0] + 1]])
        with_both = np.vstack([with_first, P[picks[1] : picks[1] + 1]])
        drop2 = (np.diag(_posterior_cov(model, with_first, P, o)).mean()
                 - np.diag(_posterior_cov(model, with_both, P, o)).mean())
        assert gains[1, o] == pytest.approx(s2 * drop2, rel=1e-6)
    assert picks[0] == int(np.argmax(before.sum(1)))
    assert after[picks].sum() == 0


def test_variance_criterion_picks_the_largest_conditioned_variance(fitted):
    C, E, pairs, Z, Y, model = fitted
    Zq = build_z(C, E, pairs[:25], np.linspace(-0.25, 1.25, 25))
    picks, gains, _ = information_order(model, Zq, 3, criterion="variance")
    var = predictive_variance(model, Zq)
    assert picks[0] == int(np.argmax(var.sum(1)))
    np.testing.assert_allclose(gains[0], var[picks[0]], rtol=1e-9)
    assert np.all(np.diff(gains.sum(1)) <= 1e-12)
    with pytest.raises(ValueError, match="criterion"):
        information_order(model, Zq, 1, criterion="entropy")


def test_density_variance_damps_the_variance_by_the_mean_similarity(fitted):
    C, E, pairs, Z, Y, model = fitted
    Zq = build_z(C, E, pairs[:25], np.linspace(-0.25, 1.25, 25))
    P = model.scale(Zq)
    got = information_order(model, Zq, 0, criterion="density_variance")[2]
    var = predictive_variance(model, Zq)
    for o in range(3):
        sim = np.exp(-model.gamma_[o] * ((P[:, None] - P[None]) ** 2).sum(-1)).mean(0)
        np.testing.assert_allclose(got[:, o], var[:, o] * sim, rtol=1e-9)


def test_information_scores_order_is_the_greedy_order(fitted):
    C, E, pairs, Z, Y, model = fitted
    Zq = build_z(C, E, pairs[:60], np.linspace(-0.25, 1.25, 60))
    scores = information_scores(model, Zq, greedy=8)
    picks, gains, after = information_order(model, Zq, 8)
    assert list(np.argsort(-scores, kind="stable")[:8]) == picks
    rest = np.setdiff1d(np.arange(len(Zq)), picks)
    np.testing.assert_allclose(scores[rest], after[rest].sum(1))
    assert scores[rest].max() <= scores[picks].min()
    assert np.all(scores > 0)
    # a bounded pool ranks only its rows of largest variance; the others score 0
    capped = information_scores(model, Zq, greedy=4, max_rows=20)
    top = np.argsort(-predictive_variance(model, Zq).sum(1))[:20]
    assert set(np.flatnonzero(capped)) == set(top)


def test_propose_candidates_greedy_batch(fitted):
    C, E, pairs, Z, Y, model = fitted
    allowed = np.unique(pairs, axis=0)[:12]
    grid = build_z(C, E, np.repeat(allowed, 9, axis=0), np.tile(np.linspace(-0.25, 1.25, 9), 12))
    for criterion in ("variance_reduction", "variance"):
        picks = propose_candidates(model, C, E, allowed, n=6, n_alpha=9, criterion=criterion)
        assert len(picks) == 6
        assert len({(p.i, p.j, round(p.alpha, 9)) for p in picks}) == 6
        order, gains, _ = information_order(model, grid, 6, criterion=criterion)
        assert [p.variance for p in picks] == pytest.approx(list(gains.sum(1)))
    assert picks[0].variance == pytest.approx(predictive_variance(model, grid).sum(1).max())
    with pytest.raises(ShapeError, match="non-empty"):
        propose_candidates(model, C, E, np.zeros((0, 2), dtype=int))


def test_learning_curves_are_deterministic_and_improve():
    *_, Zp, Yp = synthetic_blends(n_blends=120, seed=5, blend_seed=1)
    *_, Zt, Yt = synthetic_blends(n_blends=80, seed=5, blend_seed=2)
    a = learning_curve(Zp, Yp, Zt, Yt, strategy="active", n_initial=10, step=20, n_max=70)
    b = learning_curve(Zp, Yp, Zt, Yt, strategy="active", n_initial=10, step=20, n_max=70)
    r = learning_curve(Zp, Yp, Zt, Yt, strategy="random", n_initial=10, step=20, n_max=70)
    v = learning_curve(Zp, Yp, Zt, Yt, strategy="active", n_initial=10, step=20, n_max=70,
                       criterion="variance")
    assert a == b
    assert v["mse"][0] == a["mse"][0] and v["mse"][1:] != a["mse"][1:]  # they choose apart
    assert a["n_labels"] == r["n_labels"] == [10, 30, 50, 70]
    assert a["mse"][-1] < a["mse"][0] and r["mse"][-1] < r["mse"][0]
