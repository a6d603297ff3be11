"""Support vector regression of the Effort (epsilon-SVR, Gaussian RBF kernel), one per factor.

The width is the one kernel ridge cross-validation selects on the same folds (both use the
same Gaussian kernel, `app.style.kernel_ridge`); C and epsilon by an explicit grid on a
precomputed kernel, the scaler re-fitted per fold. The defaults and how they were chosen
are in `app.style.models`.
"""

from __future__ import annotations

import numpy as np
from sklearn.base import BaseEstimator, RegressorMixin
from sklearn.svm import SVR
from sklearn.utils.validation import check_is_fitted, validate_data

from app.style.kernel_ridge import DEFAULT_GAMMAS, DEFAULT_KRR_ALPHAS, krr_cv_mse
from app.style.model_design import (
    augment,
    cv_folds,
    gamma_grid,
    positive_grid,
    prior_mean,
    rbf_kernel,
    residual_targets,
    restore_shape,
    single_threaded_blas,
    standardise,
)

__all__ = ["DEFAULT_SVR_CS", "DEFAULT_SVR_EPSILONS", "TunedSVR"]

DEFAULT_SVR_CS = (0.3, 3.0)
DEFAULT_SVR_EPSILONS = (0.2, 0.5)


class TunedSVR(RegressorMixin, BaseEstimator):
    """epsilon-SVR with a Gaussian RBF kernel, one machine per output.

    For every output the kernel width is the one kernel ridge CV selects on the same folds
    (both methods use the same Gaussian kernel, sec. 8); C and epsilon are then chosen by an
    explicit K-fold grid search on the precomputed kernel. Targets are centred on their
    training mean (the SVR intercept absorbs what remains).

    Parameters
    ----------
    gammas : sequence of float
        Candidate RBF widths per feature (see :class:`TunedKernelRidge`).
    Cs : sequence of float
        Candidate box constraints.
    epsilons : sequence of float
        Candidate insensitive-tube half-widths, in Effort units.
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
    gamma_, C_, epsilon_ : (n_outputs,) chosen hyperparameters
    cv_mse_ : (n_outputs,) CV mean squared error at the chosen point
    estimators_ : list of fitted :class:`sklearn.svm.SVR` (precomputed kernel), one per output
    X_fit_ : (m, n_features) standardised training rows
    """

    def __init__(
        self,
        gammas=DEFAULT_GAMMAS,
        Cs=DEFAULT_SVR_CS,
        epsilons=DEFAULT_SVR_EPSILONS,
        cv=10,
        random_state=0,
        endpoints=False,
        prior="interpolation",
    ):
        self.gammas = gammas
        self.Cs = Cs
        self.epsilons = epsilons
        self.cv = cv
        self.random_state = random_state
        self.endpoints = endpoints
        self.prior = prior

    @single_threaded_blas
    def fit(self, X, y):
        X, y, Y = residual_targets(self, X, y)
        n_out = Y.shape[1]
        gammas = gamma_grid(self.gammas, X.shape[1])
        Cs = positive_grid(self.Cs, "Cs")
        eps = positive_grid(self.epsilons, "epsilons")
        folds = cv_folds(X.shape[0], self.cv, self.random_state)
        krr = krr_cv_mse(
            X, Y, folds, gammas, np.asarray(DEFAULT_KRR_ALPHAS), self.endpoints, self.prior
        )
        self.gamma_ = gammas[krr.min(1).argmin(0)]
        mse = np.zeros((len(Cs), len(eps), n_out))
        for tr, va in folds:
            Xt, Yt = augment(X[tr], Y[tr], self.endpoints, self.prior)
            mean, scale = standardise(Xt)
            Xs = (Xt - mean) / scale
            Xv = (X[va] - mean) / scale
            ym = Yt.mean(0)
            for gamma in np.unique(self.gamma_):
                cols = np.flatnonzero(self.gamma_ == gamma)
                K = rbf_kernel(Xs, Xs, gamma)
                Kv = rbf_kernel(Xv, Xs, gamma)
                for o in cols:
                    for c, C in enumerate(Cs):
                        for e, epsilon in enumerate(eps):
                            m = SVR(kernel="precomputed", C=C, epsilon=epsilon)
                            m.fit(K, Yt[:, o] - ym[o])
                            err = m.predict(Kv) + ym[o] - Y[va, o]
                            mse[c, e, o] += (err**2).mean()
        mse /= len(folds)
        flat = mse.reshape(-1, n_out).argmin(0)
        ci, ei = np.unravel_index(flat, mse.shape[:2])
        self.C_ = Cs[ci]
        self.epsilon_ = eps[ei]
        self.cv_mse_ = mse[ci, ei, np.arange(n_out)]
        self.cv_results_ = {"gammas": gammas, "Cs": Cs, "epsilons": eps, "mse": mse}
        Xa, Ya = augment(X, Y, self.endpoints, self.prior)
        self.x_mean_, self.x_scale_ = standardise(Xa)
        Xs = (Xa - self.x_mean_) / self.x_scale_
        self.y_mean_ = Ya.mean(0)
        self.estimators_ = []
        for o in range(n_out):
            K = rbf_kernel(Xs, Xs, self.gamma_[o])
            m = SVR(kernel="precomputed", C=self.C_[o], epsilon=self.epsilon_[o])
            self.estimators_.append(m.fit(K, Ya[:, o] - self.y_mean_[o]))
        self.X_fit_ = Xs
        self._y_1d = y.ndim == 1
        self.n_outputs_ = n_out
        return self

    @single_threaded_blas
    def predict(self, X):
        check_is_fitted(self, "estimators_")
        X = validate_data(self, X, reset=False, dtype=np.float64)
        Xs = (X - self.x_mean_) / self.x_scale_
        P = np.empty((X.shape[0], len(self.estimators_)))
        for o, m in enumerate(self.estimators_):
            P[:, o] = m.predict(rbf_kernel(Xs, self.X_fit_, self.gamma_[o]))
        P += self.y_mean_ + prior_mean(X, self.prior, self.n_outputs_)
        return restore_shape(P, self._y_1d)

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.target_tags.multi_output = True
        return tags
