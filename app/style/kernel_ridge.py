"""Kernel ridge regression of the Effort with a Gaussian RBF kernel on standardised z.

One eigen-decomposition of the training kernel per width gives the exact held-out error of
every penalty and fold (see :func:`krr_cv_mse`); the scaler is fitted once on the rows given
to ``fit`` (the identity needs one kernel matrix). The SVR (`app.style.svr`) takes its kernel
width from the same cross-validation. The defaults and how they were chosen are in
`app.style.models`.
"""

from __future__ import annotations

import numpy as np
from sklearn.base import BaseEstimator, RegressorMixin
from sklearn.utils.validation import check_is_fitted, validate_data

from app.style.model_design import (
    N_FACTORS,
    TrainingDataError,
    augment,
    cv_folds,
    endpoint_rows_with_sources,
    gamma_grid,
    positive_grid,
    prior_mean,
    rbf_kernel,
    residual_targets,
    restore_shape,
    single_threaded_blas,
    standardise,
)

__all__ = ["DEFAULT_GAMMAS", "DEFAULT_KRR_ALPHAS", "TunedKernelRidge", "krr_cv_mse"]

#: RBF widths on standardised z; gamma * n_features is the scale-free quantity, so the grid
#: is expressed per feature and divided by n_features at fit time.
DEFAULT_GAMMAS = (0.01, 0.03, 0.1, 0.3)
DEFAULT_KRR_ALPHAS = tuple(np.logspace(-4, 0, 9).tolist())


def krr_cv_mse(X, Y, folds, gammas, alphas, endpoints, prior):
    """(n_gammas, n_alphas, n_outputs) mean validation MSE over folds, in closed form.

    The scaler and the target mean are fitted once on all rows given (plus their endpoint
    rows); then for each kernel width one eigen-decomposition ``K = V diag(w) V^T`` of the
    whole kernel matrix gives, for every penalty ``lam`` and fold, the exact held-out
    prediction of a model refitted without that fold: with ``G = (K + lam I)^-1`` and ``S``
    the held-out rows (the fold and the endpoint rows derived only from it),
    ``y_S - yhat_S = (G_SS)^-1 (G y)_S``. Only the fold's own rows are scored.
    """
    n = X.shape[0]
    if endpoints:
        Xe, Ye, inc = endpoint_rows_with_sources(X)
        if Y.shape[1] != N_FACTORS:
            raise TrainingDataError(
                f"endpoints=True needs the three Effort factors as targets, got {Y.shape[1]}"
            )
        Xa = np.vstack([X, Xe])
        Ya = np.vstack([Y, Ye - prior_mean(Xe, prior, Y.shape[1])])
    else:
        Xa, Ya, inc = X, Y, np.zeros((0, n), dtype=bool)
    mean, scale = standardise(Xa)
    Xs = (Xa - mean) / scale
    Yc = Ya - Ya.mean(0)
    held = []
    for tr, va in folds:
        in_train = np.zeros(n, dtype=bool)
        in_train[tr] = True
        ends = n + np.flatnonzero(~inc[:, in_train].any(1))
        held.append((np.concatenate([va, ends]), len(va)))
    out = np.zeros((len(gammas), len(alphas), Y.shape[1]))
    for g, gamma in enumerate(gammas):
        w, V = np.linalg.eigh(rbf_kernel(Xs, Xs, gamma))
        w = np.maximum(w, 0.0)
        inv = 1.0 / (w[None, :] + alphas[:, None])  # (A, m)
        VtY = V.T @ Yc  # (m, o)
        for S, n_va in held:
            VS = V[S]  # (s, m)
            GSS = (VS[None] * inv[:, None, :]) @ VS.T  # (A, s, s)
            GyS = (VS[None] * inv[:, None, :]) @ VtY  # (A, s, o)
            resid = np.linalg.solve(GSS, GyS)[:, :n_va]  # (A, n_va, o)
            out[g] += (resid**2).mean(1)
    return out / len(folds)


class TunedKernelRidge(RegressorMixin, BaseEstimator):
    """Kernel ridge regression with a Gaussian RBF kernel on standardised z.

    The kernel width and the ridge penalty are chosen per output by K-fold CV in closed
    form (one eigen-decomposition per width serves every penalty and every fold; the
    scaler is fitted once on the rows given to ``fit``, not per fold — the held-out
    identity needs one fixed kernel matrix). Targets are centred on the training mean
    before the fit, so far from the data the prediction falls back to the mean Effort (or
    to the interpolation prior) rather than to zero.

    Parameters
    ----------
    gammas : sequence of float
        Candidate RBF widths *per feature*: the kernel is ``exp(-g / d * ||z - z'||^2)``
        on standardised z of width d.
    alphas : sequence of float
        Candidate ridge penalties.
    cv : int
        Number of folds.
    random_state : int or None
        Seed of the fold shuffle.
    endpoints : bool
        Add the free alpha=0 / alpha=1 examples to every training fold.
    prior : {"mean", "interpolation"}
        Prior mean, see :class:`TunedRidge`.

    Attributes
    ----------
    gamma_ : (n_outputs,) chosen kernel widths (absolute, on standardised z)
    alpha_ : (n_outputs,) chosen penalties
    cv_mse_ : (n_outputs,) CV mean squared error at the chosen point
    cv_results_ : dict with ``gammas``, ``alphas`` and ``mse`` (n_gammas, n_alphas, n_outputs)
    X_fit_ : (m, n_features) standardised training rows (with endpoint rows if any)
    dual_coef_ : (m, n_outputs)
    """

    def __init__(
        self,
        gammas=DEFAULT_GAMMAS,
        alphas=DEFAULT_KRR_ALPHAS,
        cv=10,
        random_state=0,
        endpoints=True,
        prior="mean",
    ):
        self.gammas = gammas
        self.alphas = alphas
        self.cv = cv
        self.random_state = random_state
        self.endpoints = endpoints
        self.prior = prior

    @single_threaded_blas
    def fit(self, X, y):
        X, y, Y = residual_targets(self, X, y)
        gammas = gamma_grid(self.gammas, X.shape[1])
        alphas = positive_grid(self.alphas, "alphas")
        folds = cv_folds(X.shape[0], self.cv, self.random_state)
        mse = krr_cv_mse(X, Y, folds, gammas, alphas, self.endpoints, self.prior)
        n_out = Y.shape[1]
        flat = mse.reshape(-1, n_out).argmin(0)
        gi, ai = np.unravel_index(flat, mse.shape[:2])
        self.gamma_ = gammas[gi]
        self.alpha_ = alphas[ai]
        self.cv_mse_ = mse[gi, ai, np.arange(n_out)]
        self.cv_results_ = {"gammas": gammas, "alphas": alphas, "mse": mse}
        self._fit_final(X, Y)
        self._y_1d = y.ndim == 1
        self.n_outputs_ = n_out
        return self

    def _fit_final(self, X, Y):
        Xa, Ya = augment(X, Y, self.endpoints, self.prior)
        self.x_mean_, self.x_scale_ = standardise(Xa)
        Xs = (Xa - self.x_mean_) / self.x_scale_
        self.y_mean_ = Ya.mean(0)
        dual = np.zeros((Xs.shape[0], Ya.shape[1]))
        for o in range(Ya.shape[1]):
            K = rbf_kernel(Xs, Xs, self.gamma_[o])
            K[np.diag_indices_from(K)] += self.alpha_[o]
            dual[:, o] = np.linalg.solve(K, Ya[:, o] - self.y_mean_[o])
        self.X_fit_ = Xs
        self.dual_coef_ = dual

    def scale(self, X: np.ndarray) -> np.ndarray:
        """Standardise raw z rows with the training scaler, (n, d) -> (n, d)."""
        return (X - self.x_mean_) / self.x_scale_

    @single_threaded_blas
    def predict(self, X):
        check_is_fitted(self, "dual_coef_")
        X = validate_data(self, X, reset=False, dtype=np.float64)
        Xs = self.scale(X)
        P = np.empty((X.shape[0], self.dual_coef_.shape[1]))
        for gamma in np.unique(self.gamma_):
            cols = np.flatnonzero(self.gamma_ == gamma)
            P[:, cols] = rbf_kernel(Xs, self.X_fit_, gamma) @ self.dual_coef_[:, cols]
        P += self.y_mean_ + prior_mean(X, self.prior, self.n_outputs_)
        return restore_shape(P, self._y_1d)

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.target_tags.multi_output = True
        return tags
