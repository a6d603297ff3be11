import time

import numpy as np
import pytest
from sklearn.kernel_ridge import KernelRidge
from sklearn.linear_model import Ridge
from sklearn.model_selection import KFold
from sklearn.preprocessing import StandardScaler
from sklearn.utils.estimator_checks import parametrize_with_checks
from threadpoolctl import threadpool_limits

from app.style.kernel_ridge import TunedKernelRidge
from app.style.model_design import TrainingDataError, endpoint_rows
from app.style.models import LinearInterpolationBaseline, hyperparameters, make_model
from app.style.ridge import TunedRidge
from app.style.svr import TunedSVR
from app.style.vocabulary import MODEL_KINDS

from .conftest import synthetic_blends, true_effort

# The baseline reads e_i, e_j and alpha from the last 2o + 1 columns of z (o targets).
# These checks fit it on 2-feature data (or 5 targets on 10 features), which cannot
# hold that layout, so the baseline rightly refuses them.
_BASELINE_LAYOUT = "fixed z layout [.., e_i, e_j, alpha] needs >= 2 n_outputs + 1 features"
BASELINE_EXPECTED_FAILURES = {
    name: _BASELINE_LAYOUT
    for name in (
        "check_estimators_overwrite_params",
        "check_estimators_fit_returns_self",
        "check_readonly_memmap_input",
        "check_regressor_multioutput",
        "check_fit_idempotent",
        "check_fit_check_is_fitted",
        "check_n_features_in",
    )
}


def _expected_failures(est):
    return BASELINE_EXPECTED_FAILURES if isinstance(est, LinearInterpolationBaseline) else {}


# The endpoint rows and the interpolation prior read the z layout and need the three
# Effort targets; sklearn's checks fit on arbitrary X and y, so they run the generic form
# (plain mean prior, no endpoint rows). The layout-specific options are tested below.
GENERIC = {"endpoints": False, "prior": "mean"}


@parametrize_with_checks(
    [
        LinearInterpolationBaseline(),
        TunedRidge(cv=3, **GENERIC),
        TunedKernelRidge(cv=3, **GENERIC),
        TunedSVR(cv=3, **GENERIC),
    ],
    expected_failed_checks=_expected_failures,
)
def test_sklearn_estimator_checks(estimator, check):
    check(estimator)


def test_baseline_uses_the_sec5_weights():
    # z = [c_i, c_j, e_i, e_j, alpha] with k = 1
    z = np.array([[0.3, -0.2, 1.0, 2.0, 3.0, -1.0, 0.0, 1.0, 0.0]])
    base = LinearInterpolationBaseline().fit(np.vstack([z, z]), np.zeros((2, 3)))
    np.testing.assert_allclose(base.predict(z), [[1.0, 2.0, 3.0]])  # alpha=0 -> e_i
    z1 = z.copy()
    z1[0, -1] = 1.0
    np.testing.assert_allclose(base.predict(z1), [[-1.0, 0.0, 1.0]])  # alpha=1 -> e_j
    z1[0, -1] = 0.25
    np.testing.assert_allclose(base.predict(z1), [[0.5, 1.5, 2.5]])


@pytest.mark.parametrize("kind", ["ridge", "krr", "svr"])
def test_models_recover_a_smooth_nonlinear_function(kind):
    # new blends of the same seed fragments, as in the sec. 8 protocol
    _, _, _, _, Z, Y = synthetic_blends(n_blends=300, noise=0.05, seed=1, blend_seed=1)
    _, _, _, _, Zt, _ = synthetic_blends(n_blends=200, noise=0.0, seed=1, blend_seed=2)
    Yt = true_effort(Zt, 3)
    model = make_model(kind).fit(Z, Y)
    mse = ((model.predict(Zt) - Yt) ** 2).mean()
    base = ((LinearInterpolationBaseline().fit(Z, Y).predict(Zt) - Yt) ** 2).mean()
    var = Yt.var(0).mean()
    if kind == "ridge":
        assert mse < 0.6 * var  # a linear model captures the trend, not the bend
    else:
        assert mse < 0.8 * base, (kind, mse, base)
        assert mse < 0.2 * var


@pytest.mark.parametrize("kind", ["ridge", "krr", "svr"])
def test_interpolation_prior_also_recovers_it(kind):
    _, _, _, _, Z, Y = synthetic_blends(n_blends=200, noise=0.05, seed=3, blend_seed=1)
    _, _, _, _, Zt, _ = synthetic_blends(n_blends=200, noise=0.0, seed=3, blend_seed=2)
    Yt = true_effort(Zt, 3)
    model = make_model(kind, prior="interpolation", endpoints=True).fit(Z, Y)
    base = ((LinearInterpolationBaseline().fit(Z, Y).predict(Zt) - Yt) ** 2).mean()
    assert ((model.predict(Zt) - Yt) ** 2).mean() < base


def _folds(n, cv, seed):
    return list(KFold(cv, shuffle=True, random_state=seed).split(np.zeros((n, 1))))


@pytest.mark.parametrize("endpoints", [False, True])
def test_krr_closed_form_cv_matches_refitting_sklearn(blends, endpoints):
    """The held-out identity equals refitting sklearn's KernelRidge without each fold."""
    with threadpool_limits(1):  # small matrices: one BLAS thread is much faster
        _check_krr_against_sklearn(blends, endpoints)


def _check_krr_against_sklearn(blends, endpoints):
    *_, Z, Y = blends
    model = TunedKernelRidge(
        gammas=(0.1, 1.0), alphas=(0.01, 0.3), cv=5, random_state=3, endpoints=endpoints
    )
    model.fit(Z, Y)
    d = Z.shape[1]
    Za = np.vstack([Z, endpoint_rows(Z)[0]]) if endpoints else Z
    sc = StandardScaler().fit(Za)  # fitted once on the rows given to fit (+ endpoint rows)
    ym = np.vstack([Y, endpoint_rows(Z)[1]]).mean(0) if endpoints else Y.mean(0)
    for g, gamma in enumerate((0.1 / d, 1.0 / d)):
        for a, alpha in enumerate((0.01, 0.3)):
            scores = []
            for tr, va in _folds(len(Z), 5, 3):
                Xt, Yt = Z[tr], Y[tr]
                if endpoints:  # only the fold's training rows give endpoint rows
                    Xe, Ee = endpoint_rows(Z[tr])
                    Xt, Yt = np.vstack([Xt, Xe]), np.vstack([Yt, Ee])
                kr = KernelRidge(alpha=alpha, kernel="rbf", gamma=gamma)
                kr.fit(sc.transform(Xt), Yt - ym)
                scores.append(((kr.predict(sc.transform(Z[va])) + ym - Y[va]) ** 2).mean(0))
            np.testing.assert_allclose(
                model.cv_results_["mse"][g, a], np.mean(scores, 0), rtol=1e-6
            )
    # the final model is sklearn's at the chosen point (per factor)
    Xf = np.vstack([Z, endpoint_rows(Z)[0]]) if endpoints else Z
    Yf = np.vstack([Y, endpoint_rows(Z)[1]]) if endpoints else Y
    for o in range(3):
        kr = KernelRidge(alpha=model.alpha_[o], kernel="rbf", gamma=model.gamma_[o])
        kr.fit(sc.transform(Xf), Yf[:, o] - ym[o])
        np.testing.assert_allclose(
            model.predict(Z[:10])[:, o],
            kr.predict(sc.transform(Z[:10])) + ym[o],
            rtol=1e-6,
            atol=1e-8,
        )


def test_ridge_closed_form_cv_matches_sklearn(blends):
    *_, Z, Y = blends
    model = TunedRidge(alphas=(0.1, 10.0), cv=4, random_state=1, endpoints=False).fit(Z, Y)
    for a, alpha in enumerate((0.1, 10.0)):
        scores = []
        for tr, va in _folds(len(Z), 4, 1):
            sc = StandardScaler().fit(Z[tr])
            r = Ridge(alpha=alpha).fit(sc.transform(Z[tr]), Y[tr])
            scores.append(((r.predict(sc.transform(Z[va])) - Y[va]) ** 2).mean(0))
        np.testing.assert_allclose(model.cv_results_["mse"][a], np.mean(scores, 0), rtol=1e-8)


def test_svr_tunes_one_machine_per_factor(blends):
    *_, Z, Y = blends
    model = TunedSVR(Cs=(0.5, 5.0), epsilons=(0.1,), cv=5).fit(Z, Y)
    assert len(model.estimators_) == 3
    assert model.C_.shape == model.gamma_.shape == (3,)
    assert model.predict(Z).shape == (len(Z), 3)
    hp = hyperparameters(model)
    assert set(hp) >= {"C", "gamma", "epsilon"} and len(hp["C"]) == 3


def test_fewer_labels_than_folds_is_a_clear_error(blends):
    *_, Z, Y = blends
    with pytest.raises(TrainingDataError, match="8 labelled examples are fewer than the 10"):
        make_model("krr").fit(Z[:8], Y[:8])


def test_unknown_kind_and_bad_prior():
    with pytest.raises(ValueError, match="unknown model kind 'gp'"):
        make_model("gp")
    with pytest.raises(ValueError, match="prior must be one of"):
        make_model("krr", prior="zero").fit(np.zeros((20, 9)), np.zeros((20, 3)))


def test_endpoint_rows_are_the_free_examples():
    z = np.array([[0.5, -0.5, 1.0, 2.0, 3.0, -1.0, 0.0, 1.0, 0.4]] * 2)  # duplicated row
    Ze, Ee = endpoint_rows(z)
    assert Ze.shape == (2, 9)
    np.testing.assert_allclose(Ze[:, -1], [0.0, 1.0])
    np.testing.assert_allclose(Ee, [[1.0, 2.0, 3.0], [-1.0, 0.0, 1.0]])
    with pytest.raises(TrainingDataError, match="at least 7 columns"):
        endpoint_rows(np.zeros((3, 4)))


@pytest.mark.parametrize("kind", MODEL_KINDS)
def test_fits_are_deterministic(kind, blends):
    *_, Z, Y = blends
    a = make_model(kind).fit(Z, Y).predict(Z[:7])
    b = make_model(kind).fit(Z, Y).predict(Z[:7])
    np.testing.assert_array_equal(a, b)


def test_one_retrain_on_105_blends_is_fast(blends):
    *_, Z, Y = blends
    for kind in MODEL_KINDS:
        t0 = time.perf_counter()
        make_model(kind).fit(Z, Y)
        # the target is < 2 s; the bound is loose because the test machine is shared
        assert time.perf_counter() - t0 < 6.0, kind
