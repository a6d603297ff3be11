"""How much of Table 1 is left to learn: noise floor, linear share, headroom and a paired test.

A test MSE against noisy labels cannot fall below the labels' own noise, and linear
interpolation of the source fragments' Effort (the baseline) already explains part of the
blend ratings. Per Effort factor:

- **noise floor** -- the expected test MSE of a perfect predictor of the latent rating. From
  test-retest pairs (the same expert rating the same item twice), the label noise variance
  is ``s2 = mean((y1 - y2)^2) / 2``; a row whose target is the mean of ``m`` expert labels
  has noise ``s2 / m`` (a machine estimate, ``m = 0``, has none), so the floor is
  ``s2 * mean(1 / m)`` over the rows with labels. Without test-retest pairs it is unknown
  (None), never guessed.
- **linear share** -- the share of the blend ratings' variance linear interpolation explains,
  ``1 - mean((E - E_linear)^2) / var(E)`` (its R^2; the baseline has no fitted parameters).
- **headroom share** of a model -- ``(MSE_linear - MSE) / (MSE_linear - floor)``: 0 is no
  better than linear, 1 reaches the noise floor. None when the floor is unknown or linear is
  already at (or below) it.
- **paired test** -- Wilcoxon signed-rank test (two-sided, :func:`scipy.stats.wilcoxon`) of
  the per-split differences ``MSE_linear - MSE`` over the random splits. A gain counts as
  *significant* when p < ``ALPHA_SIGNIFICANCE`` and the mean difference is positive.
  The random splits overlap (each row is in many test sets), so the splits are not
  independent samples and the p-value is optimistic; a gain it calls not significant is
  certainly not established.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from app.motion.errors import ShapeError
from app.style.vocabulary import FACTORS

__all__ = [
    "ALPHA_SIGNIFICANCE",
    "MIN_REPEAT_PAIRS",
    "headroom_analysis",
    "linear_share",
    "noise_floor",
    "repeat_pairs",
]

ALPHA_SIGNIFICANCE = 0.05
#: Fewer test-retest pairs than this leave the noise floor unknown.
MIN_REPEAT_PAIRS = 5


def repeat_pairs(
    items: Sequence[str], annotators: Sequence[str], E
) -> tuple[np.ndarray, np.ndarray]:
    """(first, second) ratings (p, 3) of every item an annotator rated more than once.

    An item rated ``r`` times by one annotator gives the ``r - 1`` consecutive pairs.
    """
    E = np.asarray(E, dtype=np.float64).reshape(-1, 3)
    if not (len(items) == len(annotators) == len(E)):
        raise ShapeError(
            f"items, annotators and E must have the same length, got "
            f"{len(items)}, {len(annotators)}, {len(E)}"
        )
    seen: dict[tuple[str, str], int] = {}
    first, second = [], []
    for r, key in enumerate(zip(map(str, items), map(str, annotators), strict=True)):
        if key in seen:
            first.append(E[seen[key]])
            second.append(E[r])
        seen[key] = r
    return np.array(first).reshape(-1, 3), np.array(second).reshape(-1, 3)


def noise_floor(first, second, labels_per_row) -> np.ndarray | None:
    """The test-MSE floor (3,) of rows whose targets average ``labels_per_row`` labels.

    Parameters
    ----------
    first, second : (p, 3) array_like
        Test-retest pairs (the same expert, the same item).
    labels_per_row : (n,) array_like of int
        Expert labels behind each row's target (0 for a machine estimate: no noise).

    Returns
    -------
    (3,) float64, or None with fewer than ``MIN_REPEAT_PAIRS`` pairs.

    Examples
    --------
    >>> noise_floor([[0, 0, 0]] * 5, [[1, 0, 2]] * 5, [1, 2, 0, 1]).tolist()
    [0.3125, 0.0, 1.25]
    """
    a = np.asarray(first, dtype=np.float64).reshape(-1, 3)
    b = np.asarray(second, dtype=np.float64).reshape(-1, 3)
    if a.shape != b.shape:
        raise ShapeError(f"first and second must have the same shape, got {a.shape}, {b.shape}")
    m = np.asarray(labels_per_row, dtype=np.float64).ravel()
    if len(a) < MIN_REPEAT_PAIRS or not len(m):
        return None
    s2 = ((a - b) ** 2).mean(0) / 2.0
    inv = np.where(m > 0, 1.0 / np.maximum(m, 1.0), 0.0)
    return s2 * inv.mean()


def linear_share(E, E_linear) -> np.ndarray:
    """R^2 (3,) of linear interpolation on the blend ratings: 1 - MSE_linear / var(E)."""
    E = np.asarray(E, dtype=np.float64).reshape(-1, 3)
    L = np.asarray(E_linear, dtype=np.float64).reshape(-1, 3)
    if E.shape != L.shape:
        raise ShapeError(f"E and E_linear must have the same shape, got {E.shape}, {L.shape}")
    var = E.var(0)
    mse = ((E - L) ** 2).mean(0)
    return np.where(var > 1e-12, 1.0 - mse / np.maximum(var, 1e-12), np.nan)


def _wilcoxon_p(d: np.ndarray) -> float | None:
    from scipy.stats import wilcoxon

    if len(d) < 2 or np.allclose(d, 0.0):
        return None
    return float(wilcoxon(d, alternative="two-sided", zero_method="wilcox").pvalue)


def _verdict(p: float | None, gain: float) -> str:
    if p is None or p >= ALPHA_SIGNIFICANCE:
        return "not significant"
    return "better than linear" if gain > 0 else "worse than linear"


def headroom_analysis(
    per_split: dict, floor, share, *, baseline: str = "linear"
) -> dict:
    """Per factor: floor, linear share, and each model's headroom share and paired test.

    Parameters
    ----------
    per_split : dict
        ``{method: (n_splits, 3)}`` test MSEs on the same splits (``baseline`` among them).
    floor : (3,) array_like or None
        :func:`noise_floor`; None = unknown.
    share : (3,) array_like
        :func:`linear_share`.

    Returns
    -------
    dict
        ``{factor: {"noise_floor": float | "unknown", "linear_share": float,
        "mse_linear": float, "methods": {method: {"gain", "headroom_share", "p_value",
        "significant", "verdict"}}}}``; ``headroom_share`` and ``p_value`` may be None;
        ``verdict`` is "better than linear", "worse than linear" or "not significant".
    """
    if baseline not in per_split:
        raise ShapeError(f"per_split must contain the baseline {baseline!r}")
    B = np.asarray(per_split[baseline], dtype=np.float64)
    out: dict = {}
    for i, f in enumerate(FACTORS):
        fl = None if floor is None else float(np.asarray(floor)[i])
        lin = float(B[:, i].mean())
        methods = {}
        for kind, M in per_split.items():
            if kind == baseline:
                continue
            d = B[:, i] - np.asarray(M, dtype=np.float64)[:, i]
            gain = float(d.mean())
            room = None if fl is None else lin - fl
            p = _wilcoxon_p(d)
            methods[kind] = {
                "gain": gain,
                "headroom_share": gain / room if room is not None and room > 1e-12 else None,
                "p_value": p,
                "significant": bool(p is not None and p < ALPHA_SIGNIFICANCE and gain > 0),
                "verdict": _verdict(p, gain),
            }
        s = float(np.asarray(share, dtype=np.float64)[i])
        out[f] = {
            "noise_floor": "unknown" if fl is None else fl,
            "linear_share": s if np.isfinite(s) else None,
            "mse_linear": lin,
            "methods": methods,
        }
    return out
