"""Linear ridge regression of the Effort (paper eq. 7) on standardised z, tuned by K-fold CV.

One SVD per fold gives the validation error of every penalty; the scaler is re-fitted on
every CV training fold, as ``GridSearchCV(make_pipeline(StandardScaler(), Ridge()))`` would.
The defaults and how they were chosen are in `app.style.models`.
"""

from __future__ import annotations

import numpy as np
from sklearn.base import BaseEstimator, RegressorMixin
from sklearn.utils.validation import check_is_fitted, validate_data

from app.style.model_design import (
    augment,
    cv_folds,
    positive_grid,
    prior_mean,
    residual_targets,
    restore_shape,
    single_threaded_blas,
    standardise,
)

__all__ = ["DEFAULT_RIDGE_ALPHAS", "TunedRidge"]

DEFAULT_RIDGE_ALPHAS = tuple(np.logspace(-3, 3, 13).tolist())


def _ridge_cv_mse(X, Y, folds, alphas, endpoints, prior):
    """(n_alphas, n_outputs) mean validation MSE over folds."""
    out = np.zeros((len(alphas), Y.shape[1]))
    for tr, va in folds:
        Xt, Yt = augment(X[tr], Y[tr], endpoints, prior)
        mean, scale = standardise(Xt)
        Xs = (Xt - mean) / scale
        ym = Yt.mean(0)
        U, s, Vt = np.linalg.svd(Xs, full_matrices=False)
        UtY = U.T @ (Yt - ym)  # (r, o)
        Xv = (X[va] - mean) / scale @ Vt.T  # (nv, r)
        shrink = s[None, :] / (s[None, :] ** 2 + alphas[:, None])  # (A, r)
        pred = (Xv[None] * shrink[:, None, :]) @ UtY + ym  # (A, nv, o)
        out += ((pred - Y[va][None]) ** 2).mean(1)
    return out / len(folds)


class TunedRidge(RegressorMixin, BaseEstimator):
    """Linear ridge regression (eq. 7) on standardised z, regularisation tuned by K-fold CV.

    Parameters
    ----------
    alphas : sequence of float
        Candidate L2 penalties (the paper's 1/U), one chosen per output.
    cv : int
        Number of cross-validation folds (10 in sec. 8).
    random_state : int or None
        Seed of the fold shuffle.
    endpoints : bool
        Add the free alpha=0 / alpha=1 examples to every training fold (needs z layout).
    prior : {"mean", "interpolation"}
        What the model falls back to away from its data: the training mean of each factor,
        or the linear-interpolation baseline (the model then learns the residual
        ``e - ((1 - alpha) e_i + alpha e_j)``; needs the z layout).

    Attributes
    ----------
    alpha_ : (n_outputs,) chosen penalties
    cv_mse_ : (n_outputs,) CV mean squared error at the chosen penalty
    cv_results_ : dict with ``alphas`` and ``mse`` (n_alphas, n_outputs)
    coef_ : (n_outputs, n_features) coefficients on standardised z
    """

    def __init__(
        self, alphas=DEFAULT_RIDGE_ALPHAS, cv=10, random_state=0, endpoints=True, prior="mean"
    ):
        self.alphas = alphas
        self.cv = cv
        self.random_state = random_state
        self.endpoints = endpoints
        self.prior = prior

    @single_threaded_blas
    def fit(self, X, y):
        X, y, Y = residual_targets(self, X, y)
        alphas = positive_grid(self.alphas, "alphas")
        folds = cv_folds(X.shape[0], self.cv, self.random_state)
        mse = _ridge_cv_mse(X, Y, folds, alphas, self.endpoints, self.prior)
        best = mse.argmin(0)
        self.alpha_ = alphas[best]
        self.cv_mse_ = mse[best, np.arange(Y.shape[1])]
        self.cv_results_ = {"alphas": alphas, "mse": mse}
        Xa, Ya = augment(X, Y, self.endpoints, self.prior)
        self.x_mean_, self.x_scale_ = standardise(Xa)
        Xs = (Xa - self.x_mean_) / self.x_scale_
        self.y_mean_ = Ya.mean(0)
        U, s, Vt = np.linalg.svd(Xs, full_matrices=False)
        UtY = U.T @ (Ya - self.y_mean_)
        shrink = s[None, :] / (s[None, :] ** 2 + self.alpha_[:, None])  # (o, r)
        self.coef_ = np.einsum("rf,or,ro->of", Vt, shrink, UtY)
        self._y_1d = y.ndim == 1
        self.n_outputs_ = Y.shape[1]
        return self

    @single_threaded_blas
    def predict(self, X):
        check_is_fitted(self, "coef_")
        X = validate_data(self, X, reset=False, dtype=np.float64)
        P = ((X - self.x_mean_) / self.x_scale_) @ self.coef_.T + self.y_mean_
        return restore_shape(P + prior_mean(X, self.prior, self.n_outputs_), self._y_1d)

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.target_tags.multi_output = True
        return tags
