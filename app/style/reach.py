"""Reach: which Effort values the blends of a candidate set can be predicted to have.

Eq. 12 picks, among the blends ``X^alpha_{k,l}`` of K candidate fragments (every ordered
pair, alpha in [-0.25, 1.25]), the one whose predicted Effort is closest to a target. The
set of predicted Effort values it chooses from, sampled on the alpha grid of
`app.style.inversion.predict_grid`, is the reach of those candidates. `reach` reports

- ``minimum`` / ``maximum``: per factor (flow, weight, time) the reachable range, the
  bounding box of the sampled set;
- ``nearest`` / ``distance``: the sampled point nearest the target and its Euclidean
  distance (exact for the sampled set; the golden-section refinement of eq. 12 can only get
  closer by less than one alpha step along a pair's curve).

A target is *unreachable* when that distance exceeds a tolerance: no blend of these
candidates is predicted to come close, so a transfer there gives the nearest the database
has, not the style asked for. Being inside the box is necessary, not sufficient: the box
spans the set, the set itself is a few curves through it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.motion.errors import ShapeError
from app.style.inversion import PairGrid, predict_grid
from app.style.vocabulary import ALPHA_RANGE

__all__ = ["DEFAULT_REACH_TOLERANCE", "Reach", "reach", "reach_of"]

#: Distance (Effort units) from the reachable set above which a target counts as out of
#: reach: a twelfth of the [-3, 3] scale per factor, about the spread of two experts'
#: ratings of one item.
DEFAULT_REACH_TOLERANCE = 0.5


@dataclass(frozen=True)
class Reach:
    """The reach of one candidate set and where a target lies from it.

    Attributes
    ----------
    minimum, maximum : (3,) float64
        Per factor the smallest and largest predicted Effort of the sampled set.
    nearest : (3,) float64
        The sampled point nearest the target.
    distance : float
        ``|| target - nearest ||``.
    pair : (int, int)
        Candidate indices ``(k, l)`` of ``nearest``; ``alpha`` its alpha.
    """

    minimum: np.ndarray
    maximum: np.ndarray
    nearest: np.ndarray
    distance: float
    pair: tuple[int, int]
    alpha: float

    def reachable(self, tolerance: float = DEFAULT_REACH_TOLERANCE) -> bool:
        return bool(self.distance <= tolerance)

    def clip(self, target) -> np.ndarray:
        """``target`` clamped factor by factor into [minimum, maximum]."""
        return np.clip(np.asarray(target, dtype=np.float64), self.minimum, self.maximum)


def reach(grid: PairGrid, target) -> Reach:
    """The reach of the candidates of ``grid`` and the target's place in it."""
    tgt = np.asarray(target, dtype=np.float64)
    if tgt.shape != (3,) or not np.all(np.isfinite(tgt)):
        raise ShapeError(f"target must be 3 finite numbers (flow, weight, time), got {tgt}")
    pts = grid.effort.reshape(-1, 3)
    d = np.linalg.norm(pts - tgt, axis=1)
    n = int(np.argmin(d))
    p, m = divmod(n, grid.effort.shape[1])
    return Reach(
        minimum=pts.min(axis=0),
        maximum=pts.max(axis=0),
        nearest=pts[n].copy(),
        distance=float(d[n]),
        pair=(int(grid.k[p]), int(grid.l[p])),
        alpha=float(grid.alphas[m]),
    )


def reach_of(
    model, C, E, target, *, n_alpha: int = 31, alpha_range: tuple[float, float] = ALPHA_RANGE
) -> Reach:
    """`reach` of K candidates (coefficients ``C`` (K, k), Effort ``E`` (K, 3))."""
    return reach(predict_grid(model, C, E, n_alpha=n_alpha, alpha_range=alpha_range), target)
