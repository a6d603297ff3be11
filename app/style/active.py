"""Predictive uncertainty and active learning: which blends to generate and label next.

Kernel ridge regression with an RBF kernel is the posterior mean of a Gaussian process
with the same kernel and noise variance equal to the ridge penalty (in units of the
kernel amplitude). So a fitted :class:`app.style.models.TunedKernelRidge` also gives a
posterior variance, per factor:

    var_f(z) = s2_f * (1 - k_z^T (K + lam_f I)^-1 k_z)

where ``k_z`` are kernel values between z and the training rows, and the amplitude
``s2_f = y_c^T (K + lam_f I)^-1 y_c / m`` is the maximum-likelihood scale given the
chosen width and penalty. The variance of the latent Effort (not of a new label, which
adds the noise ``s2_f * lam_f``) is what labelling a blend would reduce.

:func:`propose_candidates` scores every (pair, alpha) candidate by its summed variance and
picks a batch greedily, conditioning on each pick before the next (the variance does not
depend on the labels, so this is exact for the GP). :func:`learning_curve` measures test
MSE against the number of labels for active and random choice on a labelled pool.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_triangular

from app.motion.errors import ShapeError
from app.style.kernel_ridge import TunedKernelRidge
from app.style.model_design import rbf_kernel, single_threaded_blas
from app.style.models import make_model
from app.style.vocabulary import ALPHA_RANGE

__all__ = [
    "Proposal",
    "has_predictive_variance",
    "predictive_variance",
    "uncertainty_band",
    "propose_candidates",
    "learning_curve",
]


@dataclass(frozen=True)
class Proposal:
    """A blend worth labelling: fragments ``i``, ``j`` (indices), ``alpha``, its variance."""

    i: int
    j: int
    alpha: float
    variance: float
    per_factor: np.ndarray


class _Posterior:
    """Per-factor GP posterior of a fitted kernel ridge model."""

    def __init__(self, model: TunedKernelRidge):
        if not has_predictive_variance(model):
            raise ShapeError("predictive variance needs a fitted TunedKernelRidge model")
        self.model = model
        X = model.X_fit_
        self.factors = []
        for o in range(model.dual_coef_.shape[1]):
            g, lam = float(model.gamma_[o]), float(model.alpha_[o])
            K = rbf_kernel(X, X, g)
            Kr = K + lam * np.eye(len(X))
            L = np.linalg.cholesky(Kr)
            d = model.dual_coef_[:, o]
            s2 = float(d @ Kr @ d) / len(X)
            self.factors.append((g, lam, L, s2))

    def prior_cross(self, Zs: np.ndarray, o: int) -> tuple[np.ndarray, np.ndarray]:
        """V = L^-1 k(X, Zs) (m, n) and the posterior variance (n,) in kernel units."""
        g, _, L, _ = self.factors[o]
        k = rbf_kernel(self.model.X_fit_, Zs, g)
        V = solve_triangular(L, k, lower=True)
        return V, np.maximum(1.0 - (V * V).sum(0), 0.0)


@single_threaded_blas
def predictive_variance(model: TunedKernelRidge, Z) -> np.ndarray:
    """Posterior variance (n, 3) of the latent Effort at z vectors (n, d), Effort^2 units."""
    post = _Posterior(model)
    Zs = model.scale(np.atleast_2d(np.asarray(Z, dtype=np.float64)))
    out = np.empty((len(Zs), len(post.factors)))
    for o, (_, _, _, s2) in enumerate(post.factors):
        out[:, o] = s2 * post.prior_cross(Zs, o)[1]
    return out


def has_predictive_variance(model) -> bool:
    """Whether ``model`` gives a predictive variance (a fitted :class:`TunedKernelRidge`)."""
    return isinstance(model, TunedKernelRidge) and hasattr(model, "dual_coef_")


def uncertainty_band(model: TunedKernelRidge, Z, *, width_sd: float = 2.0) -> dict:
    """Predicted Effort with a band of ``width_sd`` posterior standard deviations.

    Parameters
    ----------
    model : fitted TunedKernelRidge
    Z : (n, d) z vectors
    width_sd : float
        Half-width of the band in standard deviations (2: about 95 % under the GP).

    Returns
    -------
    dict of (n, 3) float64 arrays: ``mean``, ``sd`` (of the latent Effort, see
    :func:`predictive_variance`; Effort units), ``lower`` = mean - width_sd * sd and
    ``upper`` = mean + width_sd * sd.
    """
    if not np.isfinite(width_sd) or width_sd <= 0:
        raise ShapeError(f"width_sd must be a positive number, got {width_sd}")
    Z = np.atleast_2d(np.asarray(Z, dtype=np.float64))
    mean = np.asarray(model.predict(Z), dtype=np.float64).reshape(len(Z), -1)
    sd = np.sqrt(predictive_variance(model, Z))
    return {"mean": mean, "sd": sd, "lower": mean - width_sd * sd, "upper": mean + width_sd * sd}


@single_threaded_blas
def propose_candidates(
    model: TunedKernelRidge,
    C,
    E,
    pairs,
    *,
    n: int = 5,
    n_alpha: int = 16,
    alpha_range: tuple[float, float] = ALPHA_RANGE,
) -> list[Proposal]:
    """The ``n`` (pair, alpha) blends whose labels would most reduce the model's uncertainty.

    Parameters
    ----------
    model : fitted TunedKernelRidge
    C : (N, k) PCA coefficients of the seed fragments; E : (N, 3) their Effort
    pairs : (P, 2) int
        Allowed (i, j) pairs (content-matched), indices into C/E.
    n : int
        Batch size.
    n_alpha : int
        Alpha samples per pair in ``alpha_range``.

    Returns
    -------
    list of Proposal, in pick order (highest remaining variance first).

    Notes
    -----
    The uncertainty is that of kernel ridge; when the deployed model is of another kind,
    fit a :class:`TunedKernelRidge` on the same rows to rank the candidates.
    """
    from app.style.features import build_z

    pr = np.asarray(pairs)
    if pr.ndim != 2 or pr.shape[1] != 2 or len(pr) == 0:
        raise ShapeError(f"pairs must be a non-empty (P, 2) integer array, got {pr.shape}")
    if n < 1:
        raise ShapeError(f"n must be >= 1, got {n}")
    alphas = np.linspace(alpha_range[0], alpha_range[1], n_alpha)
    cand_pairs = np.repeat(pr, n_alpha, axis=0)
    cand_alpha = np.tile(alphas, len(pr))
    Z = build_z(C, E, cand_pairs, cand_alpha)
    taken, per_factor = _greedy(model, Z, n)
    return [
        Proposal(int(cand_pairs[b, 0]), int(cand_pairs[b, 1]), float(cand_alpha[b]),
                 float(v.sum()), v)
        for b, v in zip(taken, per_factor, strict=True)
    ]  # fmt: skip


def learning_curve(
    Z_pool,
    E_pool,
    Z_test,
    E_test,
    *,
    strategy: str = "active",
    n_initial: int = 10,
    step: int = 5,
    n_max: int | None = None,
    seed: int = 0,
    cv: int = 10,
) -> dict:
    """Test MSE of kernel ridge against the number of labels drawn from a labelled pool.

    ``strategy="active"`` adds, at each step, the ``step`` pool rows with the largest
    summed posterior variance (greedy, conditioned on each pick); ``"random"`` adds random
    rows. Both start from the same ``n_initial`` random rows.

    Returns
    -------
    dict ``{"n_labels": [...], "mse": [...], "mse_per_factor": [[flow, weight, time], ...]}``
    """
    Zp = np.asarray(Z_pool, dtype=np.float64)
    Ep = np.asarray(E_pool, dtype=np.float64)
    Zt = np.asarray(Z_test, dtype=np.float64)
    Et = np.asarray(E_test, dtype=np.float64)
    if strategy not in ("active", "random"):
        raise ValueError(f"strategy must be 'active' or 'random', got {strategy!r}")
    n_max = len(Zp) if n_max is None else min(n_max, len(Zp))
    if not 2 <= n_initial <= n_max:
        raise ShapeError(f"n_initial must lie in 2..{n_max}, got {n_initial}")
    rng = np.random.default_rng(seed)
    chosen = list(rng.choice(len(Zp), n_initial, replace=False))
    out = {"n_labels": [], "mse": [], "mse_per_factor": []}
    while True:
        idx = np.array(chosen)
        model = make_model("krr", cv=min(cv, len(idx)), random_state=seed).fit(Zp[idx], Ep[idx])
        err = ((model.predict(Zt) - Et) ** 2).mean(0)
        out["n_labels"].append(len(idx))
        out["mse"].append(float(err.mean()))
        out["mse_per_factor"].append(err.tolist())
        if len(idx) >= n_max:
            break
        k = min(step, n_max - len(idx))
        rest = np.setdiff1d(np.arange(len(Zp)), idx)
        if strategy == "random":
            chosen += list(rng.choice(rest, k, replace=False))
        else:
            chosen += [int(rest[t]) for t in _greedy(model, Zp[rest], k)[0]]
    return out


def _greedy(model: TunedKernelRidge, Z: np.ndarray, k: int) -> tuple[list, list]:
    """Greedy max-variance batch of ``k`` rows of Z (exact GP conditioning on each pick).

    Returns the picked row indices and, for each, its per-factor variance (3,) at the time
    it was picked (Effort^2 units).
    """
    post = _Posterior(model)
    Zs = model.scale(Z)
    state = []
    for o, (g, lam, _, s2) in enumerate(post.factors):
        V, v = post.prior_cross(Zs, o)
        state.append({"g": g, "lam": lam, "s2": s2, "V": V, "var": v, "res": []})
    taken: list[int] = []
    picked_var: list[np.ndarray] = []
    for _ in range(min(k, len(Z))):
        score = sum(f["s2"] * f["var"] for f in state)
        score[taken] = -np.inf
        b = int(np.argmax(score))
        taken.append(b)
        picked_var.append(np.array([f["s2"] * f["var"][b] for f in state]))
        for f in state:
            # covariance with the pick under the posterior conditioned on earlier picks
            cov = rbf_kernel(Zs, Zs[b : b + 1], f["g"])[:, 0] - f["V"].T @ f["V"][:, b]
            for r in f["res"]:
                cov = cov - r * r[b]
            r = cov / np.sqrt(cov[b] + f["lam"])
            f["res"].append(r)
            f["var"] = np.maximum(f["var"] - r * r, 0.0)
    return taken, picked_var
