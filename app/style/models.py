"""Style regressors of sec. 6 and 8: the linear-interpolation baseline, ridge, kernel ridge, SVR.

Every model maps a feature vector ``z = [c_i, c_j, e_i, e_j, alpha]`` (see
:mod:`app.style.features`) to the three LMA-Effort factors ``(flow, weight, time)`` of the
space-time blend ``X^alpha_{i,j}``. All four follow scikit-learn's estimator conventions:
``__init__`` only stores hyperparameters, ``fit(Z, E)`` validates and returns ``self``,
learned attributes end in ``_``, and ``predict(Z)`` returns an ``(n, n_outputs)`` array
(``(n,)`` when fitted on a 1-D target).

The tuned models choose their hyperparameters by K-fold cross-validation (10 folds by
default, as in sec. 8) *inside* ``fit``, so a model only ever sees the rows it is fitted on
(in the Table 1 protocol: the training split). Feature standardisation is part of each
model. Hyperparameters are tuned separately for each Effort factor.

- Ridge: one SVD per fold gives the validation error of every penalty; the scaler is
  re-fitted on every CV training fold, as ``GridSearchCV(make_pipeline(StandardScaler(),
  Ridge()))`` would.
- Kernel ridge: one eigen-decomposition of the training kernel per width gives the exact
  held-out error of every penalty and fold (see :func:`_krr_cv_mse`); the scaler is fitted
  once on the rows given to ``fit`` (the identity needs one kernel matrix).
- SVR: the width is the one kernel ridge CV selects on the same folds (both use the same
  Gaussian kernel); C and epsilon by an explicit grid on a precomputed kernel, the scaler
  re-fitted per fold.

Endpoint examples (``endpoints=True``): a blend at alpha=0 is X_i itself, so its Effort is
e_i, and e_j at alpha=1. Those rows can be derived from every training row's own z vector
(its c_i, c_j, e_i, e_j), so the models add them to each training fold (never scored, and
never derived from a validation fold); see :func:`endpoint_rows`.

Prior mean (``prior``): ``"mean"`` centres the targets on their training mean (a model
falls back to the mean Effort away from its data); ``"interpolation"`` learns the residual
from the linear-interpolation baseline instead, so the endpoint knowledge is built in.

Defaults were chosen by the Table 1 protocol on the Bandai benchmark
(``python -m bench.bench_style --compare 100``: 60 fragments, 105 blends labelled by the
simulated annotator, 100 splits, the same splits for every variant). Mean test MSE over
flow/weight/time (the linear-interpolation baseline scored 0.236 on 500 splits)::

    model   mean prior   mean prior     interp. prior  interp. prior
            no endpoints endpoints      no endpoints   endpoints
    ridge   0.453        0.394          0.242          0.237
    krr     0.321        0.212 (best)   0.243          0.225
    svr     0.454        0.327          0.243          0.234

Endpoint rows lowered the MSE in every case, so ridge and kernel ridge use them by default
(kernel ridge with endpoints and the mean prior is the best variant). Ridge keeps the mean
prior of the paper's eq. 7 (linear in z). The SVR defaults to the interpolation prior
without endpoint rows: adding them gains 0.009 but doubles its fit (libsvm on three times
the rows; 0.07 s -> 0.15 s CPU for 85 rows), which would push the 500-split protocol from
about 68 s to about 100 s of CPU.
"""

from __future__ import annotations

import functools
import logging
from dataclasses import dataclass

import numpy as np
from sklearn.base import BaseEstimator, RegressorMixin
from sklearn.model_selection import KFold
from sklearn.svm import SVR
from sklearn.utils.validation import check_is_fitted, validate_data
from threadpoolctl import ThreadpoolController

from app.motion.errors import MotionError
from app.style.vocabulary import FACTORS, MODEL_KINDS

__all__ = [
    "N_TAIL",
    "TrainingDataError",
    "LinearInterpolationBaseline",
    "TunedRidge",
    "TunedKernelRidge",
    "TunedSVR",
    "make_model",
    "endpoint_rows",
    "rbf_kernel",
    "hyperparameters",
]

log = logging.getLogger(__name__)

#: Prior means of the tuned models: the training mean, or the linear interpolation.
PRIORS = ("mean", "interpolation")
#: Width of the fixed tail of z: e_i (3), e_j (3), alpha (1).
N_TAIL = 7
N_FACTORS = len(FACTORS)

DEFAULT_RIDGE_ALPHAS = tuple(np.logspace(-3, 3, 13).tolist())
#: RBF widths on standardised z; gamma * n_features is the scale-free quantity, so the grid
#: is expressed per feature and divided by n_features at fit time.
DEFAULT_GAMMAS = (0.01, 0.03, 0.1, 0.3)
DEFAULT_KRR_ALPHAS = tuple(np.logspace(-4, 0, 9).tolist())
DEFAULT_SVR_CS = (0.3, 3.0)
DEFAULT_SVR_EPSILONS = (0.2, 0.5)


_THREADPOOLS = ThreadpoolController()


def single_threaded_blas(func):
    """Run ``func`` with one BLAS thread.

    The matrices here are small (about 100 x 100); multi-threaded BLAS on them is slower
    than one thread, by orders of magnitude when the cores are busy, and parallelism is
    taken over whole fits or evaluation splits instead.
    """

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        with _THREADPOOLS.limit(limits=1, user_api="blas"):
            return func(*args, **kwargs)

    return wrapper


class TrainingDataError(MotionError):
    """The training data cannot support the requested fit (too few rows, bad layout)."""


# ----------------------------------------------------------------------------- helpers


def rbf_kernel(A: np.ndarray, B: np.ndarray, gamma: float) -> np.ndarray:
    """Gaussian RBF kernel ``exp(-gamma * ||a - b||^2)``.

    Parameters
    ----------
    A : (n, d) float64
    B : (m, d) float64
    gamma : float
        Inverse squared length scale (units of 1 / feature^2).

    Returns
    -------
    (n, m) float64
    """
    sq = (A * A).sum(1)[:, None] + (B * B).sum(1)[None, :] - 2.0 * (A @ B.T)
    np.maximum(sq, 0.0, out=sq)
    return np.exp(-gamma * sq)


def endpoint_rows(Z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Free training examples at alpha=0 (Effort e_i) and alpha=1 (Effort e_j).

    Parameters
    ----------
    Z : (n, d) float64
        z vectors with the layout ``[c_i, c_j, e_i, e_j, alpha]`` (d >= 7).

    Returns
    -------
    Z_end : (m, d) float64
        Unique rows with alpha set to 0 or 1 (m <= 2 n).
    E_end : (m, 3) float64
        The matching Effort, e_i for alpha=0 and e_j for alpha=1.

    Examples
    --------
    >>> z = np.array([[0.5, -0.5, 1.0, 2.0, 3.0, -1.0, 0.0, 1.0, 0.4]])  # k = 1
    >>> Ze, Ee = endpoint_rows(z)
    >>> Ze[:, -1].tolist(), Ee.tolist()
    ([0.0, 1.0], [[1.0, 2.0, 3.0], [-1.0, 0.0, 1.0]])
    """
    Ze, Ee, _ = _endpoint_rows_with_sources(Z)
    return Ze, Ee


def _endpoint_rows_with_sources(Z):
    """Endpoint rows, their Effort, and an (m, n) bool incidence: row u comes from z_r."""
    Z = np.asarray(Z, dtype=np.float64)
    if Z.ndim != 2 or Z.shape[1] < N_TAIL:
        raise TrainingDataError(
            f"endpoint rows need z vectors with at least {N_TAIL} columns "
            f"[c_i, c_j, e_i, e_j, alpha], got shape {Z.shape}"
        )
    n = Z.shape[0]
    z0 = Z.copy()
    z0[:, -1] = 0.0
    z1 = Z.copy()
    z1[:, -1] = 1.0
    Zs = np.vstack([z0, z1])
    Es = np.vstack([Z[:, -7:-4], Z[:, -4:-1]])
    _, keep, inverse = np.unique(Zs, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(keep, kind="stable")  # keep first-appearance order
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)
    incidence = np.zeros((keep.size, n), dtype=bool)
    incidence[rank[inverse.ravel()], np.tile(np.arange(n), 2)] = True
    kept = keep[order]
    return Zs[kept], Es[kept], incidence


def _as_2d_targets(y: np.ndarray) -> np.ndarray:
    return y.reshape(len(y), -1)


def _restore_shape(Y: np.ndarray, was_1d: bool) -> np.ndarray:
    return Y[:, 0] if was_1d else Y


def _folds(n: int, cv: int, random_state: int | None) -> list[tuple[np.ndarray, np.ndarray]]:
    if not isinstance(cv, int | np.integer) or cv < 2:
        raise TrainingDataError(f"cv must be an integer >= 2, got {cv!r}")
    if n < cv:
        raise TrainingDataError(
            f"{n} labelled examples are fewer than the {cv} cross-validation folds; "
            f"label at least {cv} blends or lower the number of folds"
        )
    kf = KFold(n_splits=cv, shuffle=True, random_state=random_state)
    return list(kf.split(np.zeros((n, 1))))


def interpolation_prior(Z: np.ndarray) -> np.ndarray:
    """The linear-interpolation Effort ``(1 - alpha) e_i + alpha e_j`` of z rows, (n, 3)."""
    a = Z[:, -1:]
    return (1.0 - a) * Z[:, -7:-4] + a * Z[:, -4:-1]


def _check_prior(prior: str, X: np.ndarray, Y: np.ndarray) -> None:
    if prior not in PRIORS:
        raise ValueError(f"prior must be one of {PRIORS}, got {prior!r}")
    if prior == "interpolation" and (X.shape[1] < N_TAIL or Y.shape[1] != N_FACTORS):
        raise TrainingDataError(
            "prior='interpolation' needs z vectors [c_i, c_j, e_i, e_j, alpha] "
            f"(>= {N_TAIL} columns) and the 3 Effort factors as targets; "
            f"got X {X.shape}, y {Y.shape}"
        )


def _prior(X: np.ndarray, prior: str, n_out: int) -> np.ndarray:
    """Prior mean added to the learned residual: zeros or the interpolation baseline."""
    if prior == "interpolation":
        return interpolation_prior(X)
    return np.zeros((X.shape[0], n_out))


def _augment(
    X: np.ndarray, R: np.ndarray, endpoints: bool, prior: str = "mean"
) -> tuple[np.ndarray, np.ndarray]:
    """Training rows plus endpoint rows; ``R`` holds targets minus the prior mean."""
    if not endpoints:
        return X, R
    if R.shape[1] != N_FACTORS:
        raise TrainingDataError(
            f"endpoints=True needs the three Effort factors as targets, got {R.shape[1]} columns"
        )
    Xe, Ye = endpoint_rows(X)
    Re = Ye - _prior(Xe, prior, R.shape[1])
    return np.vstack([X, Xe]), np.vstack([R, Re])


def _standardise(X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    mean = X.mean(0)
    scale = X.std(0)
    scale[scale < 1e-12] = 1.0
    return mean, scale


def _check_cv_inputs(est, X, y):
    X, y = validate_data(est, X, y, multi_output=True, y_numeric=True, dtype=np.float64)
    if X.shape[0] < 2:
        raise ValueError(f"need at least 2 samples to fit, got n_samples = {X.shape[0]}")
    return X, y


def _gamma_grid(gammas, n_features: int) -> np.ndarray:
    g = np.asarray(gammas, dtype=np.float64)
    if g.ndim != 1 or g.size == 0 or np.any(g <= 0):
        raise ValueError(f"gammas must be a non-empty sequence of positive floats, got {gammas!r}")
    return g / max(n_features, 1)


def _positive_grid(values, name: str) -> np.ndarray:
    v = np.asarray(values, dtype=np.float64)
    if v.ndim != 1 or v.size == 0 or np.any(v <= 0):
        raise ValueError(f"{name} must be a non-empty sequence of positive floats, got {values!r}")
    return v


# ----------------------------------------------------------------------------- baseline


class LinearInterpolationBaseline(RegressorMixin, BaseEstimator):
    """Linear style interpolation: ``e = (1 - alpha) * e_i + alpha * e_j``.

    The model of previous work that sec. 8 compares against. The paper prints it as
    ``e = alpha * e_i + (1 - alpha) * e_j``, with the weights swapped relative to the
    space-time interpolation of sec. 5, ``X^alpha_{i,j}(k) = (1 - alpha) X_i(...) +
    alpha X_j(...)``: there alpha=0 reproduces X_i and alpha=1 reproduces X_j. Applying the
    same weights to the styles is the only form for which the baseline is right at both
    endpoints (a blend at alpha=0 *is* X_i and has Effort e_i), so that is the form used here.

    It has no parameters; ``fit`` only validates the input and records its width. With o
    target columns (3 for Effort), ``predict`` reads e_i, e_j and alpha from the fixed
    tail of z: columns ``[-2o-1 : -o-1]``, ``[-o-1 : -1]`` and ``-1`` (for o = 3 that is
    ``[-7:-4]``, ``[-4:-1]``, ``-1``, the layout of :func:`app.style.features.build_z`).
    """

    def fit(self, X, y):
        """Validate ``X`` (n, d >= 2o + 1) and ``y`` (n, o); returns ``self``."""
        X, y = validate_data(self, X, y, multi_output=True, y_numeric=True, dtype=np.float64)
        o = 1 if y.ndim == 1 else y.shape[1]
        if X.shape[1] < 2 * o + 1:
            raise ValueError(
                f"the linear-interpolation baseline needs z vectors ending in [e_i, e_j, alpha] "
                f"({2 * o + 1} columns for {o} targets), got n_features = {X.shape[1]}"
            )
        self.n_outputs_ = o
        self._y_1d = y.ndim == 1
        return self

    def predict(self, X):
        """Interpolated targets, (n, o) (or (n,) after a 1-D fit)."""
        check_is_fitted(self, "n_outputs_")
        X = validate_data(self, X, reset=False, dtype=np.float64)
        o = self.n_outputs_
        a = X[:, -1:]
        P = (1.0 - a) * X[:, -2 * o - 1 : -o - 1] + a * X[:, -o - 1 : -1]
        return _restore_shape(P, self._y_1d)

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.target_tags.multi_output = True
        tags.regressor_tags.poor_score = True
        return tags


# ----------------------------------------------------------------------------- ridge


def _ridge_cv_mse(X, Y, folds, alphas, endpoints, prior):
    """(n_alphas, n_outputs) mean validation MSE over folds."""
    out = np.zeros((len(alphas), Y.shape[1]))
    for tr, va in folds:
        Xt, Yt = _augment(X[tr], Y[tr], endpoints, prior)
        mean, scale = _standardise(Xt)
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
        X, y = _check_cv_inputs(self, X, y)
        Y = _as_2d_targets(y)
        _check_prior(self.prior, X, Y)
        Y = Y - _prior(X, self.prior, Y.shape[1])
        alphas = _positive_grid(self.alphas, "alphas")
        folds = _folds(X.shape[0], self.cv, self.random_state)
        mse = _ridge_cv_mse(X, Y, folds, alphas, self.endpoints, self.prior)
        best = mse.argmin(0)
        self.alpha_ = alphas[best]
        self.cv_mse_ = mse[best, np.arange(Y.shape[1])]
        self.cv_results_ = {"alphas": alphas, "mse": mse}
        Xa, Ya = _augment(X, Y, self.endpoints, self.prior)
        self.x_mean_, self.x_scale_ = _standardise(Xa)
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
        return _restore_shape(P + _prior(X, self.prior, self.n_outputs_), self._y_1d)

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.target_tags.multi_output = True
        return tags


# ----------------------------------------------------------------------------- kernel ridge


def _krr_cv_mse(X, Y, folds, gammas, alphas, endpoints, prior):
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
        Xe, Ye, inc = _endpoint_rows_with_sources(X)
        if Y.shape[1] != N_FACTORS:
            raise TrainingDataError(
                f"endpoints=True needs the three Effort factors as targets, got {Y.shape[1]}"
            )
        Xa = np.vstack([X, Xe])
        Ya = np.vstack([Y, Ye - _prior(Xe, prior, Y.shape[1])])
    else:
        Xa, Ya, inc = X, Y, np.zeros((0, n), dtype=bool)
    mean, scale = _standardise(Xa)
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
        X, y = _check_cv_inputs(self, X, y)
        Y = _as_2d_targets(y)
        _check_prior(self.prior, X, Y)
        Y = Y - _prior(X, self.prior, Y.shape[1])
        gammas = _gamma_grid(self.gammas, X.shape[1])
        alphas = _positive_grid(self.alphas, "alphas")
        folds = _folds(X.shape[0], self.cv, self.random_state)
        mse = _krr_cv_mse(X, Y, folds, gammas, alphas, self.endpoints, self.prior)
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
        Xa, Ya = _augment(X, Y, self.endpoints, self.prior)
        self.x_mean_, self.x_scale_ = _standardise(Xa)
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
        P += self.y_mean_ + _prior(X, self.prior, self.n_outputs_)
        return _restore_shape(P, self._y_1d)

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.target_tags.multi_output = True
        return tags


# ----------------------------------------------------------------------------- SVR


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
        X, y = _check_cv_inputs(self, X, y)
        Y = _as_2d_targets(y)
        _check_prior(self.prior, X, Y)
        Y = Y - _prior(X, self.prior, Y.shape[1])
        n_out = Y.shape[1]
        gammas = _gamma_grid(self.gammas, X.shape[1])
        Cs = _positive_grid(self.Cs, "Cs")
        eps = _positive_grid(self.epsilons, "epsilons")
        folds = _folds(X.shape[0], self.cv, self.random_state)
        krr = _krr_cv_mse(
            X, Y, folds, gammas, np.asarray(DEFAULT_KRR_ALPHAS), self.endpoints, self.prior
        )
        self.gamma_ = gammas[krr.min(1).argmin(0)]
        mse = np.zeros((len(Cs), len(eps), n_out))
        for tr, va in folds:
            Xt, Yt = _augment(X[tr], Y[tr], self.endpoints, self.prior)
            mean, scale = _standardise(Xt)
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
        Xa, Ya = _augment(X, Y, self.endpoints, self.prior)
        self.x_mean_, self.x_scale_ = _standardise(Xa)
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
        P += self.y_mean_ + _prior(X, self.prior, self.n_outputs_)
        return _restore_shape(P, self._y_1d)

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.target_tags.multi_output = True
        return tags


# ----------------------------------------------------------------------------- factory


@dataclass(frozen=True)
class _Spec:
    cls: type
    label: str


_SPECS = {
    "linear": _Spec(LinearInterpolationBaseline, "Linear Interpolation"),
    "ridge": _Spec(TunedRidge, "Linear Ridge Regression"),
    "krr": _Spec(TunedKernelRidge, "Kernel Ridge Regression"),
    "svr": _Spec(TunedSVR, "Support Vector Regression"),
}

#: Column titles of Table 1, by model kind.
MODEL_LABELS = {k: s.label for k, s in _SPECS.items()}


def make_model(kind: str, **params) -> BaseEstimator:
    """A fresh, unfitted model of the given kind.

    Parameters
    ----------
    kind : {"linear", "ridge", "krr", "svr"}
    **params
        Hyperparameter-grid overrides passed to the constructor (``cv``, ``random_state``,
        ``endpoints``, grids). ``endpoints`` is ignored by the baseline.

    Raises
    ------
    ValueError
        For an unknown kind.
    """
    spec = _SPECS.get(kind)
    if spec is None:
        raise ValueError(f"unknown model kind {kind!r}; expected one of {', '.join(MODEL_KINDS)}")
    if spec.cls is LinearInterpolationBaseline:
        return LinearInterpolationBaseline()
    return spec.cls(**params)


def hyperparameters(model: BaseEstimator) -> dict:
    """The hyperparameters a fitted model chose, as JSON-ready lists (one value per output)."""
    out: dict = {}
    for name in ("alpha_", "gamma_", "C_", "epsilon_"):
        if hasattr(model, name):
            out[name.rstrip("_")] = np.asarray(getattr(model, name)).tolist()
    if hasattr(model, "endpoints"):
        out["endpoints"] = bool(model.endpoints)
    if hasattr(model, "prior"):
        out["prior"] = str(model.prior)
    if hasattr(model, "cv"):
        out["cv"] = int(model.cv)
    return out
