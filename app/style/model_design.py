"""The training rows of the style regressors (`app.style.models`): what every model kind shares.

A regressor learns Effort ``(flow, weight, time)`` from z vectors ``[c_i, c_j, e_i, e_j,
alpha]`` (:mod:`app.style.features`). This module holds what the kinds do alike with those
rows: the free endpoint examples at alpha=0 and alpha=1 (:func:`endpoint_rows`), the prior
mean a model learns the residual from (:func:`interpolation_prior`, :func:`prior_mean`), the
cross-validation folds, the feature scaler, the validated hyperparameter grids, the Gaussian
RBF kernel, and the one-BLAS-thread decorator the fits run under. The model kinds are in
`app.style.ridge`, `app.style.kernel_ridge` and `app.style.svr`; the baseline and the
factory in `app.style.models`.
"""

from __future__ import annotations

import functools

import numpy as np
from sklearn.model_selection import KFold
from sklearn.utils.validation import validate_data
from threadpoolctl import ThreadpoolController

from app.motion.errors import MotionError
from app.style.vocabulary import FACTORS

__all__ = [
    "N_TAIL",
    "PRIORS",
    "TrainingDataError",
    "endpoint_rows",
    "interpolation_prior",
    "rbf_kernel",
    "single_threaded_blas",
]

#: Prior means of the tuned models: the training mean, or the linear interpolation.
PRIORS = ("mean", "interpolation")
#: Width of the fixed tail of z: e_i (3), e_j (3), alpha (1).
N_TAIL = 7
N_FACTORS = len(FACTORS)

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
    Ze, Ee, _ = endpoint_rows_with_sources(Z)
    return Ze, Ee


def endpoint_rows_with_sources(Z):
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


def as_2d_targets(y: np.ndarray) -> np.ndarray:
    return y.reshape(len(y), -1)


def restore_shape(Y: np.ndarray, was_1d: bool) -> np.ndarray:
    return Y[:, 0] if was_1d else Y


def cv_folds(n: int, cv: int, random_state: int | None) -> list[tuple[np.ndarray, np.ndarray]]:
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


def check_prior(prior: str, X: np.ndarray, Y: np.ndarray) -> None:
    if prior not in PRIORS:
        raise ValueError(f"prior must be one of {PRIORS}, got {prior!r}")
    if prior == "interpolation" and (X.shape[1] < N_TAIL or Y.shape[1] != N_FACTORS):
        raise TrainingDataError(
            "prior='interpolation' needs z vectors [c_i, c_j, e_i, e_j, alpha] "
            f"(>= {N_TAIL} columns) and the 3 Effort factors as targets; "
            f"got X {X.shape}, y {Y.shape}"
        )


def prior_mean(X: np.ndarray, prior: str, n_out: int) -> np.ndarray:
    """Prior mean added to the learned residual: zeros or the interpolation baseline."""
    if prior == "interpolation":
        return interpolation_prior(X)
    return np.zeros((X.shape[0], n_out))


def augment(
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
    Re = Ye - prior_mean(Xe, prior, R.shape[1])
    return np.vstack([X, Xe]), np.vstack([R, Re])


def standardise(X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    mean = X.mean(0)
    scale = X.std(0)
    scale[scale < 1e-12] = 1.0
    return mean, scale


def check_cv_inputs(est, X, y):
    X, y = validate_data(est, X, y, multi_output=True, y_numeric=True, dtype=np.float64)
    if X.shape[0] < 2:
        raise ValueError(f"need at least 2 samples to fit, got n_samples = {X.shape[0]}")
    return X, y


def residual_targets(est, X, y) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """What every regressor's ``fit`` starts from: the checked ``X`` and ``y``, and the
    targets as 2-D rows minus the estimator's prior mean (the residual it learns)."""
    X, y = check_cv_inputs(est, X, y)
    Y = as_2d_targets(y)
    check_prior(est.prior, X, Y)
    return X, y, Y - prior_mean(X, est.prior, Y.shape[1])


def gamma_grid(gammas, n_features: int) -> np.ndarray:
    g = np.asarray(gammas, dtype=np.float64)
    if g.ndim != 1 or g.size == 0 or np.any(g <= 0):
        raise ValueError(f"gammas must be a non-empty sequence of positive floats, got {gammas!r}")
    return g / max(n_features, 1)


def positive_grid(values, name: str) -> np.ndarray:
    v = np.asarray(values, dtype=np.float64)
    if v.ndim != 1 or v.size == 0 or np.any(v <= 0):
        raise ValueError(f"{name} must be a non-empty sequence of positive floats, got {values!r}")
    return v
