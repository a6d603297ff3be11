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
  held-out error of every penalty and fold (see :func:`app.style.kernel_ridge.krr_cv_mse`);
  the scaler is fitted once on the rows given to ``fit`` (the identity needs one kernel
  matrix).
- SVR: the width is the one kernel ridge CV selects on the same folds (both use the same
  Gaussian kernel); C and epsilon by an explicit grid on a precomputed kernel, the scaler
  re-fitted per fold.

Endpoint examples (``endpoints=True``): a blend at alpha=0 is X_i itself, so its Effort is
e_i, and e_j at alpha=1. Those rows can be derived from every training row's own z vector
(its c_i, c_j, e_i, e_j), so the models add them to each training fold (never scored, and
never derived from a validation fold); see :func:`app.style.model_design.endpoint_rows`.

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

Where the code lives: this module holds the baseline and the factory (:func:`make_model`,
:func:`hyperparameters`, ``MODEL_LABELS``); the tuned kinds are `app.style.ridge`,
`app.style.kernel_ridge` and `app.style.svr`, over the training rows they share
(`app.style.model_design`: endpoint rows, priors, folds, scaler, grids, the RBF kernel).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from sklearn.base import BaseEstimator, RegressorMixin
from sklearn.utils.validation import check_is_fitted, validate_data

# The model kinds are imported here for the factory; a pickled model (an artefact stored
# before the kinds had modules of their own) also finds its class under this module.
from app.style.kernel_ridge import TunedKernelRidge
from app.style.model_design import restore_shape
from app.style.ridge import TunedRidge
from app.style.svr import TunedSVR
from app.style.vocabulary import MODEL_KINDS

__all__ = [
    "LinearInterpolationBaseline",
    "MODEL_LABELS",
    "make_model",
    "hyperparameters",
]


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
        return restore_shape(P, self._y_1d)

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.target_tags.multi_output = True
        tags.regressor_tags.poor_score = True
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
