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

Information criteria
--------------------
How much labelling a candidate ``x`` is worth, per factor, summed over the three factors
(Effort^2 units), under the same GP posterior:

- ``"variance_reduction"`` (the default; Cohn's ALC, integrated variance): the expected
  reduction of the posterior variance averaged over a reference set ``P`` of inputs (the
  candidate pool itself, or an even subsample of it), from adding a noisy label at x:

      gain_f(x) = mean_p cov_f(p, x)^2 / (s2_f * lam_f + var_f(x))

  It is closed form and does not depend on the labels. The pool stands for where the
  model will be used, so points in dense parts of it count more, and a candidate at the
  edge of the input space (an extreme alpha), where the variance is largest but few other
  points are, counts less than under ``"variance"``.
- ``"density_variance"`` (information density): var_f(x) times the mean prior kernel
  similarity of x to the reference set, mean_p k_f(p, x) in [0, 1]: the variance, damped
  where few candidates are.
- ``"variance"``: the posterior variance var(x) itself (the largest first). It picks the
  ends of the alpha range and the edges of the input space.

:func:`information_order` picks greedily, conditioning the posterior on each pick before
the next (exact for the GP, since neither criterion depends on the labels), so a batch is
spread out rather than ``n`` copies of the best point. :func:`information_scores` turns
that order into one number per candidate, the score the labelling queue stores;
:func:`propose_candidates` plans new blends with it and :func:`learning_curve` measures
test MSE against the number of labels for active and random choice on a labelled pool.

Measured on Bandai, the labels active choice needs to reach random choice's mean test MSE
at 100 labels (simulated / non-linear rater): on the core alone (``bench_active_curve``, 20
seeds) ``"variance"`` 83 / 72, ``"variance_reduction"`` 83 / 93, ``"density_variance"``
91 / 82; through the service (``bench_active_service``, three experts)
``"variance_reduction"`` 54 / 69 over 20 seeds (39 / 72 over the first 10) and
``"variance"`` 40 / 76 over those 10, the 39 and 40 resting on one seed whose random-choice
model ended far off (91 and 84 without it). Every criterion is
well ahead of random choice up to about 60 labels, and the curves converge after it; the
differences between criteria are within the noise of these figures.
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
    "CRITERIA",
    "DEFAULT_CRITERION",
    "Proposal",
    "has_predictive_variance",
    "information_order",
    "information_scores",
    "predictive_variance",
    "uncertainty_band",
    "propose_candidates",
    "learning_curve",
]

#: The information criteria (see the module notes).
CRITERIA = ("variance_reduction", "density_variance", "variance")
DEFAULT_CRITERION = "variance_reduction"
#: At most this many reference rows for ``"variance_reduction"`` (an even subsample).
MAX_REFERENCE = 1000
#: ... and at most this many (reference x candidate) cells per factor (bounds the memory).
MAX_REFERENCE_CELLS = 5_000_000


@dataclass(frozen=True)
class Proposal:
    """A blend worth labelling: fragments ``i``, ``j`` (indices), ``alpha``, its score.

    ``variance`` is the summed score of the criterion at the time of the pick (Effort^2;
    for ``"variance"`` the posterior variance, for ``"variance_reduction"`` the expected
    reduction of the mean posterior variance over the candidates), ``per_factor`` its
    three parts.
    """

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


# --- the greedy order -------------------------------------------------------------------


def _reference_rows(n: int, max_rows: int | None) -> np.ndarray:
    """An even subsample of ``range(n)``: at most ``max_rows`` rows and
    ``MAX_REFERENCE_CELLS / n`` (at least 32)."""
    cap = max(32, MAX_REFERENCE_CELLS // max(n, 1))
    cap = min(cap, MAX_REFERENCE if max_rows is None else max_rows)
    if n <= cap:
        return np.arange(n)
    return np.unique(np.linspace(0, n - 1, cap).round().astype(np.int64))


class _Factor:
    """One factor's posterior over the candidates, conditioned on the picks so far."""

    def __init__(
        self, post: _Posterior, Zs: np.ndarray, o: int, ref: np.ndarray | None, density: bool
    ):
        self.g, self.lam, _, self.s2 = post.factors[o]
        self.Zs = Zs
        self.V, self.var = post.prior_cross(Zs, o)
        self.res: list[np.ndarray] = []
        self.ref, self.density, self.cross = ref, None, None
        if ref is not None and density:  # mean prior similarity to the reference rows
            self.density = rbf_kernel(Zs[ref], Zs, self.g).mean(0)
        elif ref is not None:  # (R, n) posterior covariance of the reference rows with all
            self.cross = rbf_kernel(Zs[ref], Zs, self.g) - self.V[:, ref].T @ self.V

    def score(self) -> np.ndarray:
        """The criterion at every candidate (Effort^2)."""
        if self.density is not None:
            return self.s2 * self.var * self.density
        if self.cross is None:
            return self.s2 * self.var
        return self.s2 * (self.cross * self.cross).mean(0) / (self.lam + self.var)

    def condition(self, b: int) -> None:
        """Condition on a noisy label at candidate ``b``."""
        cov = rbf_kernel(self.Zs, self.Zs[b : b + 1], self.g)[:, 0] - self.V.T @ self.V[:, b]
        for r in self.res:
            cov = cov - r * r[b]
        r = cov / np.sqrt(max(cov[b], 0.0) + self.lam)
        self.res.append(r)
        self.var = np.maximum(self.var - r * r, 0.0)
        if self.cross is not None:
            self.cross -= np.outer(r[self.ref], r)


@single_threaded_blas
def information_order(
    model: TunedKernelRidge,
    Z,
    k: int,
    *,
    criterion: str = DEFAULT_CRITERION,
    max_reference: int | None = None,
) -> tuple[list[int], np.ndarray, np.ndarray]:
    """Greedy order of the ``k`` most informative rows of ``Z`` (see the module notes).

    Parameters
    ----------
    model : fitted TunedKernelRidge
    Z : (n, d) z vectors of the candidates
    k : int
        How many picks (at most n).
    criterion : one of :data:`CRITERIA`
    max_reference : int, optional
        Reference rows of ``"variance_reduction"`` and ``"density_variance"`` (an even
        subsample of the candidates;
        default ``MAX_REFERENCE``, fewer when the candidates are many).

    Returns
    -------
    picks : list of k row indices, in pick order
    gains : (k, 3) the criterion of each pick per factor at the time it was picked
        (conditioned on the earlier picks), Effort^2
    after : (n, 3) the criterion at every row conditioned on all ``k`` picks (0 at them)
    """
    if criterion not in CRITERIA:
        raise ValueError(f"criterion must be one of {', '.join(CRITERIA)}, got {criterion!r}")
    post = _Posterior(model)
    Zs = model.scale(np.atleast_2d(np.asarray(Z, dtype=np.float64)))
    ref = None if criterion == "variance" else _reference_rows(len(Zs), max_reference)
    density = criterion == "density_variance"
    factors = [_Factor(post, Zs, o, ref, density) for o in range(len(post.factors))]
    taken: list[int] = []
    gains = np.zeros((min(k, len(Zs)), len(factors)))
    for t in range(len(gains)):
        per = np.stack([f.score() for f in factors], axis=1)
        total = per.sum(1)
        total[taken] = -np.inf
        b = int(np.argmax(total))
        taken.append(b)
        gains[t] = per[b]
        for f in factors:
            f.condition(b)
    after = np.stack([f.score() for f in factors], axis=1)
    after[taken] = 0.0
    return taken, gains, after


def information_scores(
    model: TunedKernelRidge,
    Z,
    *,
    greedy: int = 50,
    criterion: str = DEFAULT_CRITERION,
    max_reference: int | None = None,
    max_rows: int | None = None,
) -> np.ndarray:
    """One information score (n,) per row of ``Z``: what labelling it is worth, Effort^2.

    The first ``greedy`` rows of :func:`information_order` score their gain at the time of
    their pick, i.e. given that the rows picked before them are labelled too; every other
    row scores its gain given all ``greedy`` picks. So ordering by the score, the largest
    first, hands out the greedy batch first (a spread-out batch, not near-copies of one
    point), then the rest by their remaining value. For ``"variance_reduction"`` the score
    is the expected reduction of the mean posterior variance over the candidates (summed
    over the three factors), for ``"variance"`` the posterior variance.

    ``max_rows`` bounds the work on large pools: beyond it only the ``max_rows`` rows of
    largest posterior variance (computed in chunks) are ranked, and the others score 0.
    """
    Zs = np.atleast_2d(np.asarray(Z, dtype=np.float64))
    out = np.zeros(len(Zs))
    if not len(Zs):
        return out
    rows = np.arange(len(Zs))
    if max_rows is not None and len(Zs) > max_rows:
        chunk = max(1, max_rows)
        var = np.concatenate([
            predictive_variance(model, Zs[s : s + chunk]).sum(1)
            for s in range(0, len(Zs), chunk)
        ])
        rows = np.sort(np.argsort(-var, kind="stable")[:max_rows])
    taken, gains, after = information_order(
        model, Zs[rows], min(greedy, len(rows)), criterion=criterion,
        max_reference=max_reference,
    )
    out[rows] = after.sum(1)
    # a later greedy gain may exceed an earlier one by rounding (or, for variance reduction,
    # rarely in fact): keep the stored order the greedy order
    out[rows[taken]] = np.minimum.accumulate(gains.sum(1))
    return out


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
    criterion: str = DEFAULT_CRITERION,
) -> list[Proposal]:
    """The ``n`` (pair, alpha) blends whose labels would tell the model most.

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
    criterion : see :data:`CRITERIA`; the reference set of ``"variance_reduction"`` is
        the candidate grid itself.

    Returns
    -------
    list of Proposal, in greedy pick order (:func:`information_order`).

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
    taken, per_factor, _ = information_order(model, Z, n, criterion=criterion)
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
    criterion: str = DEFAULT_CRITERION,
) -> dict:
    """Test MSE of kernel ridge against the number of labels drawn from a labelled pool.

    ``strategy="active"`` adds, at each step, the ``step`` unlabelled pool rows picked by
    :func:`information_order` under ``criterion`` (greedy, conditioned on each pick; the
    reference set of ``"variance_reduction"`` is the unlabelled pool); ``"random"`` adds
    random rows. Both start from the same ``n_initial`` random rows.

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
            picks = information_order(model, Zp[rest], k, criterion=criterion)[0]
            chosen += [int(rest[t]) for t in picks]
    return out
