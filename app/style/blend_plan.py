"""Blend planning (sec. 5): which fragment pairs are blended, at which alpha.

One plan for both ways of generating blends: the service (:mod:`app.services.blends`, pairs
from the stored content matches, fragment ids) and the dataset folder
(:mod:`app.folders.dataset`, pairs from :func:`pairs_within_groups`, fragment positions).
Both hand :func:`plan_blends` plain arrays and get the same kind of answer.

The rules, in order:

1. **Pairs.** Only the candidate pairs given, each an unordered content match ``(i, j)``
   (the blend is ``X^alpha`` of ``i`` and ``j``, ``alpha = 0`` is ``i``). Content matching
   decides the pairs: the service's matches and :func:`pairs_within_groups` both come from
   :func:`app.motion.clustering.content_groups`, so fragments with an action name pair only
   with the same action.
2. **Draws.** Strategy "random": pair uniformly among the candidates and alpha uniformly in
   ``[alpha_min, alpha_max]``, rounded to ``decimals``, from ``numpy.random.default_rng(seed)``
   (``count`` pair indices, then ``count`` alphas). Strategy "active": the caller's
   ranked proposals, best first (:mod:`app.services.active`).
3. **Short blends are never planned.** A draw whose blend would have fewer than
   ``min_frames`` frames is replaced by the next draw, and so is a draw that repeats an
   earlier one. ``T_alpha = max(2, round((1 - alpha) T_i + alpha T_j))``
   (:func:`app.motion.time_warp.blend_length`) is known from the two lengths, so the
   rule needs no blend to be computed and the plan stays a function of its inputs: a re-run
   finds the same plan and a large plan can be split among jobs. A blend of a few frames
   (extrapolating far from a long fragment towards a short one) shows nothing a rater can
   judge and would only be flagged or filtered later; replacing the draw keeps the plan at
   ``count`` blends. Random replacements come from further rounds of draws (the same
   generator, after the first ``count``), so a plan without short or repeated draws is
   exactly the first ``count`` draws. After ``max_rounds`` rounds (or when the proposals
   run out) the plan is shorter than ``count``; :class:`BlendPlan` says how many draws
   were replaced and why.

Quality flags (foot skating, jitter, ...) are not part of the plan: they need the blend
(:func:`app.motion.quality.compare_to_seeds`); the service stores them with each blend.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.motion.errors import ShapeError
from app.motion.time_warp import blend_length

__all__ = [
    "ALPHA_DECIMALS",
    "MIN_BLEND_FRAMES",
    "MAX_DRAW_ROUNDS",
    "BlendPlan",
    "pairs_within_groups",
    "plan_blends",
]

#: Decimals alpha is rounded to (the service's unique key holds the rounded value).
ALPHA_DECIMALS = 3
#: Fewest frames a planned blend may have.
MIN_BLEND_FRAMES = 8
#: Rounds of random draws that may replace short or repeated draws.
MAX_DRAW_ROUNDS = 20


@dataclass(frozen=True)
class BlendPlan:
    """The planned blends, in draw order.

    Attributes
    ----------
    pairs : (n, 2) int64
        The pair of each blend, as given in the candidates (ids or positions).
    alpha : (n,) float64
        Its alpha, rounded to the plan's decimals.
    n_short : int
        Draws replaced because their blend would be shorter than ``min_frames``.
    n_repeated : int
        Draws replaced because an earlier draw was the same (pair, alpha).
    """

    pairs: np.ndarray
    alpha: np.ndarray
    n_short: int = 0
    n_repeated: int = 0

    def __len__(self) -> int:
        return len(self.alpha)

    def items(self) -> list[tuple[int, int, float]]:
        """``[(i, j, alpha), ...]`` as plain Python numbers."""
        return [
            (int(i), int(j), float(a))
            for (i, j), a in zip(self.pairs.tolist(), self.alpha.tolist(), strict=True)
        ]


def pairs_within_groups(groups) -> np.ndarray:
    """Every unordered pair ``(i, j)``, ``i < j``, of positions in the same group.

    Parameters
    ----------
    groups : array_like, shape (N,), int
        A content group per item (:func:`app.motion.clustering.content_groups`).

    Returns
    -------
    numpy.ndarray, shape (P, 2), int64, sorted by ``i`` then ``j``.

    Examples
    --------
    >>> pairs_within_groups([0, 1, 0, 1, 2, 0]).tolist()
    [[0, 2], [0, 5], [1, 3], [2, 5]]
    """
    g = np.asarray(groups)
    if g.ndim != 1:
        raise ShapeError(f"groups must have shape (N,), got {g.shape}")
    i, j = np.triu_indices(len(g), k=1)
    keep = g[i] == g[j]
    return np.stack([i[keep], j[keep]], axis=1).astype(np.int64)


def _as_pairs(pairs) -> np.ndarray:
    p = np.asarray(pairs, dtype=np.int64)
    if p.size == 0:
        return np.zeros((0, 2), dtype=np.int64)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ShapeError(f"pairs must have shape (P, 2), got {p.shape}")
    return p


def plan_blends(
    pairs,
    count: int,
    alpha_min: float,
    alpha_max: float,
    *,
    seed: int = 0,
    lengths=None,
    min_frames: int = MIN_BLEND_FRAMES,
    propose=None,
    decimals: int = ALPHA_DECIMALS,
    max_rounds: int = MAX_DRAW_ROUNDS,
) -> BlendPlan:
    """Plan up to ``count`` blends of candidate pairs (module notes give the rules).

    Parameters
    ----------
    pairs : array_like, shape (P, 2), int
        Candidate pairs (fragment ids or positions; returned as given).
    count : int
        Blends wanted (>= 1).
    alpha_min, alpha_max : float
        Range of random alphas (``alpha_min <= alpha_max``).
    seed : int
        Seed of the random draws (unused with ``propose``).
    lengths : array_like, shape (P, 2), int, optional
        Frames of each pair's two fragments. Without it no draw counts as short.
    min_frames : int
        Fewest frames of a planned blend.
    propose : callable, optional
        Ranked draws instead of random ones (strategy "active"): ``propose(n)`` returns
        ``(pair_index (m,) int, alpha (m,) float)``, the best ``m <= n`` draws, indices into
        ``pairs``, the best ``n`` a prefix of the best ``n + 1``. When draws are replaced
        it is called again for more; planning stops when it has no new ones.
    decimals : int
        Alpha is rounded to this many decimals.
    max_rounds : int
        Rounds of draws at most (the first included).

    Returns
    -------
    BlendPlan
        Empty when there are no pairs.

    Examples
    --------
    >>> plan = plan_blends([[1, 2]], 3, 0.0, 1.0, seed=0, lengths=[[30, 30]])
    >>> len(plan), plan.pairs.tolist()
    (3, [[1, 2], [1, 2], [1, 2]])
    >>> plan_blends([[1, 2]], 2, 1.25, 1.25, lengths=[[100, 4]]).n_short
    40
    """
    count, P, L = _checked(count, alpha_min, alpha_max, pairs, lengths)
    if len(P) == 0:
        return BlendPlan(np.zeros((0, 2), dtype=np.int64), np.zeros(0))
    rng = np.random.default_rng(seed) if propose is None else None

    taken: list[int] = []
    alpha_out: list[float] = []
    seen: set[tuple[int, int, float]] = set()
    n_short = n_repeated = consumed = 0
    for _round in range(max_rounds):
        missing = count - len(taken)
        if missing == 0:
            break
        if rng is not None:
            which = rng.integers(len(P), size=missing)
            alphas = rng.uniform(alpha_min, alpha_max, size=missing)
        else:
            which, alphas = _proposals(propose(consumed + missing), len(P))
            which, alphas = which[consumed:], alphas[consumed:]
            if len(which) == 0:
                break
            consumed += len(which)
        alphas = np.round(alphas, decimals)
        short = np.zeros(len(which), dtype=bool)
        if L is not None:
            short = blend_length(L[which, 0], L[which, 1], alphas) < min_frames
        for k, a, s in zip(which.tolist(), alphas.tolist(), short.tolist(), strict=True):
            if len(taken) == count:
                break
            if s:
                n_short += 1
                continue
            key = (int(P[k, 0]), int(P[k, 1]), a)
            if key in seen:
                n_repeated += 1
                continue
            seen.add(key)
            taken.append(k)
            alpha_out.append(a)
    return BlendPlan(
        P[np.asarray(taken, dtype=np.int64)].reshape(-1, 2),
        np.asarray(alpha_out, dtype=np.float64),
        n_short,
        n_repeated,
    )


def _checked(count, alpha_min, alpha_max, pairs, lengths):
    """``count`` as an int >= 1, the pairs (P, 2) and their lengths (P, 2) or None, after
    checking the alpha range."""
    count = int(count)
    if count < 1:
        raise ShapeError(f"count must be >= 1, got {count}")
    if not (np.isfinite(alpha_min) and np.isfinite(alpha_max) and alpha_min <= alpha_max):
        raise ShapeError(f"alpha range must be finite and ordered, got [{alpha_min}, {alpha_max}]")
    P = _as_pairs(pairs)
    L = None
    if lengths is not None:
        L = np.asarray(lengths, dtype=np.int64).reshape(-1, 2)
        if L.shape != P.shape:
            raise ShapeError(f"lengths must have the shape of pairs {P.shape}, got {L.shape}")
    return count, P, L


def _proposals(value, n_pairs: int) -> tuple[np.ndarray, np.ndarray]:
    try:
        which, alphas = value
    except (TypeError, ValueError):
        raise ShapeError("propose(n) must return (pair indices, alphas)") from None
    which = np.asarray(which, dtype=np.int64).reshape(-1)
    alphas = np.asarray(alphas, dtype=np.float64).reshape(-1)
    if which.shape != alphas.shape:
        raise ShapeError(f"propose(n) gave {which.shape} pair indices and {alphas.shape} alphas")
    if which.size and (which.min() < 0 or which.max() >= n_pairs):
        raise ShapeError(f"proposed pair indices must lie in [0, {n_pairs})")
    return which, alphas
