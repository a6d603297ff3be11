"""Style inversion, eq. 12 of sec. 7.2.

Given a target Effort ``e_bar`` and a cluster of K candidate fragments (their PCA content
coefficients ``c_k`` and Effort ``e_k``), find

    alpha*, k*, l* = argmin_{alpha, k != l} || e_bar - f(z^alpha_{k,l}) ||

f is evaluated at M values of alpha evenly spaced in [-0.25, 1.25] for every ordered pair
(k, l), k != l, in a single vectorised ``predict`` call on K (K - 1) M rows; the best
sample of each pair brackets a golden-section search that refines alpha. Refinement runs
on the ``n_refine`` best pairs at once (one ``predict`` call per golden-section step), so
the runner-ups are refined too and the best refined pair wins.

:func:`predict_grid` is that first stage alone (every ordered pair, M values of alpha); the
reach of a candidate set (`app.style.reach`) is read off it, and `invert_style` accepts
it precomputed. :func:`style_curves` evaluates f along alpha for chosen pairs (Figure 1).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from app.motion.errors import ShapeError
from app.style.vocabulary import ALPHA_RANGE

__all__ = [
    "EXTRAPOLATION_PENALTY",
    "Candidate",
    "InversionResult",
    "PairGrid",
    "extrapolation_cost",
    "invert_style",
    "predict_grid",
    "style_curves",
]

#: Extrapolation guard of eq. 12 (Effort units per alpha^2 beyond [0, 1]): the choice
#: minimises ``|| e_bar - f(z) || + penalty * excess(alpha)^2``, excess the distance of
#: alpha outside [0, 1]. The model is least reliable there: its mean distance from the
#: noise-free simulated rating of 25 same-content Bandai blends (bench_transfer) was 0.43
#: at alpha 0, 0.47 at 1, 0.63 at -0.25 and 0.67 at 1.25, about ``0.2`` more at an excess
#: of 0.25 (``3.2 * 0.25^2``), so a blend out there must be predicted that much closer to
#: win; 0 switches the guard off (the paper's plain eq. 12).
EXTRAPOLATION_PENALTY = 3.2
_INV_PHI = (np.sqrt(5.0) - 1.0) / 2.0  # 0.618...


@dataclass(frozen=True)
class Candidate:
    """One (pair, alpha) solution of eq. 12.

    Attributes
    ----------
    k, l : int
        Indices into the candidate arrays of the two source fragments (blend X^alpha_{k,l}).
    alpha : float
        Interpolation parameter in the search range.
    predicted : (3,) float64
        f(z^alpha_{k,l}), predicted (flow, weight, time).
    distance : float
        ``|| e_bar - predicted ||`` (Euclidean, Effort units).
    """

    k: int
    l: int
    alpha: float
    predicted: np.ndarray
    distance: float


@dataclass(frozen=True)
class InversionResult:
    """Solution of eq. 12: the best candidate and the runner-ups (best first)."""

    alpha: float
    k: int
    l: int
    predicted: np.ndarray
    distance: float
    target: np.ndarray
    runner_ups: list[Candidate] = field(default_factory=list)
    n_predictions: int = 0

    @property
    def best(self) -> Candidate:
        return Candidate(self.k, self.l, self.alpha, self.predicted, self.distance)


def _z_rows(C, E, k, l, alpha) -> np.ndarray:
    """z rows (n, 2d + 7) for index arrays k, l (n,) and alpha (n,)."""
    return np.hstack([C[k], C[l], E[k], E[l], alpha[:, None]])


def _check_candidates(C, E) -> tuple[np.ndarray, np.ndarray]:
    C = np.asarray(C, dtype=np.float64)
    E = np.asarray(E, dtype=np.float64)
    if C.ndim != 2 or E.shape != (C.shape[0], 3):
        raise ShapeError(
            f"candidate coefficients must be (K, k) and Effort (K, 3), got {C.shape}, {E.shape}"
        )
    if C.shape[0] < 2:
        raise ShapeError(f"eq. 12 needs at least 2 candidate fragments, got {C.shape[0]}")
    if not (np.all(np.isfinite(C)) and np.all(np.isfinite(E))):
        raise ShapeError("candidate coefficients and Effort must be finite")
    return C, E


@dataclass(frozen=True)
class PairGrid:
    """Predicted Effort of every ordered candidate pair at evenly spaced alpha.

    Attributes
    ----------
    k, l : (P,) int
        The ordered pairs ``k != l`` (indices into the candidate arrays).
    alphas : (M,) float64
    effort : (P, M, 3) float64
        ``f(z^alpha_{k,l})``.
    """

    k: np.ndarray
    l: np.ndarray
    alphas: np.ndarray
    effort: np.ndarray


def predict_grid(
    model, C, E, *, n_alpha: int = 31, alpha_range: tuple[float, float] = ALPHA_RANGE
) -> PairGrid:
    """f at ``n_alpha`` values of alpha in ``alpha_range`` for every ordered pair of the K
    candidates, in one ``predict`` call on K (K - 1) M rows."""
    C, E = _check_candidates(C, E)
    lo, hi = float(alpha_range[0]), float(alpha_range[1])
    if not lo < hi:
        raise ShapeError(f"alpha_range must be increasing, got {alpha_range}")
    if n_alpha < 3:
        raise ShapeError(f"n_alpha must be >= 3, got {n_alpha}")
    K = C.shape[0]
    kk, ll = np.nonzero(~np.eye(K, dtype=bool))  # ordered pairs k != l, (P,)
    alphas = np.linspace(lo, hi, n_alpha)
    rows_k = np.repeat(kk, n_alpha)
    rows_l = np.repeat(ll, n_alpha)
    rows_a = np.tile(alphas, kk.size)
    pred = np.asarray(model.predict(_z_rows(C, E, rows_k, rows_l, rows_a)), dtype=np.float64)
    return PairGrid(kk, ll, alphas, pred.reshape(kk.size, n_alpha, 3))


def extrapolation_cost(alpha, penalty: float) -> np.ndarray:
    """``penalty * excess^2``, excess how far ``alpha`` lies outside [0, 1]."""
    a = np.asarray(alpha, dtype=np.float64)
    excess = np.maximum(0.0, np.maximum(-a, a - 1.0))
    return penalty * excess**2


def invert_style(
    model,
    target,
    C,
    E,
    *,
    n_alpha: int = 31,
    alpha_range: tuple[float, float] = ALPHA_RANGE,
    n_refine: int = 4,
    n_runner_ups: int = 3,
    tol: float = 1e-5,
    max_iter: int = 60,
    grid: PairGrid | None = None,
    extrapolation_penalty: float = 0.0,
) -> InversionResult:
    """Solve eq. 12 for one target style.

    Parameters
    ----------
    model : object with ``predict(Z) -> (n, 3)``
        A fitted style model (any of :mod:`app.style.models`).
    target : (3,) array_like
        Target Effort e_bar (flow, weight, time).
    C : (K, k) array_like
        PCA content coefficients of the K candidate fragments.
    E : (K, 3) array_like
        Their Effort.
    n_alpha : int
        M, the alpha samples per pair (>= 3).
    alpha_range : (float, float)
        Search interval; [-0.25, 1.25] in the paper (extrapolation allowed).
    n_refine : int
        Pairs whose best sample is refined by golden-section search.
    n_runner_ups : int
        Runner-up candidates returned (distinct pairs, best first).
    tol : float
        Golden-section stopping width in alpha.
    max_iter : int
        Golden-section iteration cap.
    grid : PairGrid, optional
        `predict_grid` of the same model and candidates, when already computed (its
        alphas replace ``n_alpha`` and ``alpha_range``).
    extrapolation_penalty : float
        Guard against the model's extrapolation: pairs and alphas are chosen by
        ``distance + extrapolation_cost(alpha, penalty)`` (see `EXTRAPOLATION_PENALTY`);
        the reported distances stay ``|| e_bar - f ||``. 0 (default) is plain eq. 12.

    Returns
    -------
    InversionResult
    """
    C, E = _check_candidates(C, E)
    tgt = np.asarray(target, dtype=np.float64)
    if tgt.shape != (3,) or not np.all(np.isfinite(tgt)):
        raise ShapeError(f"target must be 3 finite numbers (flow, weight, time), got {tgt.shape}")
    if grid is None:
        grid = predict_grid(model, C, E, n_alpha=n_alpha, alpha_range=alpha_range)
        n_pred = grid.effort.shape[0] * grid.effort.shape[1]
    else:
        n_pred = 0
    if extrapolation_penalty < 0 or not np.isfinite(extrapolation_penalty):
        raise ShapeError(f"extrapolation_penalty must be >= 0, got {extrapolation_penalty}")
    scan = _scan_grid(grid, tgt, extrapolation_penalty)
    n_keep = max(1, n_refine, n_runner_ups + 1)
    top = scan.order[: min(len(scan.order), n_keep)]
    refine = top[: max(1, min(n_refine, len(top)))]

    # golden-section search on [alpha_{m-1}, alpha_{m+1}] of every refined pair, in step
    alphas = grid.alphas
    lo, hi = float(alphas[0]), float(alphas[-1])
    step = alphas[1] - alphas[0]
    a = np.clip(alphas[scan.best_m[refine]] - step, lo, hi)
    b = np.clip(alphas[scan.best_m[refine]] + step, lo, hi)
    x_ref, d_ref, p_ref, n_refined = _golden_section(
        model, C, E, grid.k[refine], grid.l[refine], tgt, a, b,
        extrapolation_penalty, tol, max_iter,
    )  # fmt: skip
    n_pred += n_refined

    cands = _ranked(grid, scan, tgt, top, refine, x_ref, d_ref, p_ref)
    best = cands[0]
    return InversionResult(
        alpha=best.alpha,
        k=best.k,
        l=best.l,
        predicted=best.predicted,
        distance=best.distance,
        target=tgt,
        runner_ups=cands[1 : 1 + n_runner_ups],
        n_predictions=n_pred,
    )


@dataclass(frozen=True)
class _Scan:
    """The grid stage of eq. 12: every sample's distance and guarded cost, each pair's best."""

    pred: np.ndarray  # (P * M, 3) predicted Effort of every sample
    dist: np.ndarray  # (P, M) distance to the target
    cost: np.ndarray  # (P, M) distance plus the extrapolation cost
    best_m: np.ndarray  # (P,) each pair's cheapest sample
    order: np.ndarray  # (P,) pairs by that cost, cheapest first (stable)


def _scan_grid(grid: PairGrid, tgt: np.ndarray, extrapolation_penalty: float) -> _Scan:
    """Score every (pair, alpha) sample of ``grid`` against the target."""
    P, n_alpha = grid.effort.shape[:2]
    pred = grid.effort.reshape(P * n_alpha, 3)
    dist = np.linalg.norm(pred - tgt, axis=1).reshape(P, n_alpha)
    cost = dist + extrapolation_cost(grid.alphas, extrapolation_penalty)[None, :]
    best_m = cost.argmin(1)  # (P,)
    best_d = cost[np.arange(P), best_m]
    order = np.argsort(best_d, kind="stable")
    return _Scan(pred, dist, cost, best_m, order)


def _golden_section(model, C, E, rk, rl, tgt, a, b, extrapolation_penalty, tol, max_iter):
    """Golden-section search of the guarded distance over alpha in [a, b], pairs in step.

    Returns the refined alphas, their guarded distances and predictions (one row per pair
    ``(rk, rl)``), and how many predictions the model made.
    """

    def objective(x):
        p = np.asarray(model.predict(_z_rows(C, E, rk, rl, x)), dtype=np.float64)
        return np.linalg.norm(p - tgt, axis=1) + extrapolation_cost(x, extrapolation_penalty), p

    n = len(rk)
    x1 = b - _INV_PHI * (b - a)
    x2 = a + _INV_PHI * (b - a)
    f1, _ = objective(x1)
    f2, _ = objective(x2)
    n_pred = 2 * n
    for _ in range(max_iter):
        if np.all(b - a <= tol):
            break
        left = f1 < f2  # the minimum lies in [a, x2]: drop (x2, b]; else drop [a, x1)
        b = np.where(left, x2, b)
        a = np.where(left, a, x1)
        new_x1 = np.where(left, b - _INV_PHI * (b - a), x2)
        new_x2 = np.where(left, x1, a + _INV_PHI * (b - a))
        f_eval, _ = objective(np.where(left, new_x1, new_x2))
        n_pred += n
        f1, f2 = np.where(left, f_eval, f2), np.where(left, f1, f_eval)
        x1, x2 = new_x1, new_x2
    x_ref = 0.5 * (a + b)
    d_ref, p_ref = objective(x_ref)
    return x_ref, d_ref, p_ref, n_pred + n


def _ranked(grid: PairGrid, scan: _Scan, tgt, top, refine, x_ref, d_ref, p_ref) -> list[Candidate]:
    """The kept pairs' candidates, by guarded objective (refined or grid sample, the better)."""
    kk, ll, alphas = grid.k, grid.l, grid.alphas
    n_alpha = grid.effort.shape[1]
    cost, dist, pred = scan.cost, scan.dist, scan.pred

    def sample(pidx) -> tuple[float, Candidate]:
        m = scan.best_m[pidx]
        return (float(cost[pidx, m]), Candidate(
            int(kk[pidx]), int(ll[pidx]), float(alphas[m]),
            pred[pidx * n_alpha + m].copy(), float(dist[pidx, m]),
        ))  # fmt: skip

    scored: list[tuple[float, Candidate]] = []  # (guarded objective, candidate)
    for r, pidx in enumerate(refine):
        m = scan.best_m[pidx]
        if cost[pidx, m] < d_ref[r]:  # the grid sample beat the refinement (flat objective)
            scored.append(sample(pidx))
        else:
            raw = float(np.linalg.norm(p_ref[r] - tgt))
            scored.append((float(d_ref[r]), Candidate(
                int(kk[pidx]), int(ll[pidx]), float(x_ref[r]), p_ref[r].copy(), raw
            )))  # fmt: skip
    for pidx in top[len(refine) :]:
        scored.append(sample(pidx))
    scored.sort(key=lambda sc: sc[0])
    return [c for _, c in scored]


def style_curves(model, C, E, pairs, *, n_alpha: int = 31, alpha_range=ALPHA_RANGE) -> dict:
    """Predicted Effort along alpha for chosen pairs (Figure 1).

    Parameters
    ----------
    model : fitted style model
    C : (K, k) PCA coefficients; E : (K, 3) Effort
    pairs : (p, 2) int indices into C/E
    n_alpha : int
        Samples in ``alpha_range``.

    Returns
    -------
    dict
        ``{"alpha": (n_alpha,), "pairs": (p, 2), "effort": (p, n_alpha, 3)}``, arrays.
    """
    C, E = _check_candidates(C, E)
    pr = np.asarray(pairs)
    if pr.ndim != 2 or pr.shape[1] != 2 or not np.issubdtype(pr.dtype, np.integer):
        raise ShapeError(f"pairs must be a (p, 2) integer array, got {pr.shape}")
    if pr.min() < 0 or pr.max() >= C.shape[0]:
        raise ShapeError(f"pair indices must lie in 0..{C.shape[0] - 1}")
    alphas = np.linspace(alpha_range[0], alpha_range[1], n_alpha)
    k = np.repeat(pr[:, 0], n_alpha)
    l = np.repeat(pr[:, 1], n_alpha)
    a = np.tile(alphas, len(pr))
    pred = np.asarray(model.predict(_z_rows(C, E, k, l, a)), dtype=np.float64)
    return {"alpha": alphas, "pairs": pr, "effort": pred.reshape(len(pr), n_alpha, 3)}
