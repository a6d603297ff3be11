"""Agreement between experts per Effort factor, and each expert's test-retest consistency.

Statistics (numpy only):

- :func:`icc` -- intraclass correlation of an (n items, k raters) matrix without gaps,
  Shrout & Fleiss (1979): ICC(2,1) two-way random effects, absolute agreement, single
  rater (default), or ICC(3,1) two-way mixed, consistency.
- :func:`krippendorff_alpha_interval` -- Krippendorff's alpha with the interval metric
  (squared differences) for a (raters, items) matrix with NaN for missing ratings.

The report uses first ratings by experts (no machine estimates, no hidden repeats). ICC
needs a complete block: starting from all experts, the one whose removal most increases the
number of items rated by everyone left is dropped while that helps. Test-retest is the
ICC(2,1) of (first rating, hidden repeat) pairs of one expert. Each expert also shows the
offset (bias) and scale per factor that training removes from their labels
(:func:`app.services.training.combined_efforts`, the core's
:func:`app.style.experts.fit_calibration`); an expert who shares too few items with another
expert keeps bias 0 and scale 1 and is marked ``calibrated: false``.
"""

from __future__ import annotations

from typing import Any, cast

import numpy as np
from sqlalchemy import select
from sqlalchemy.orm import Session

from app.services.training import combined_efforts
from app.style.vocabulary import FACTORS
from app.tables.labels import Label
from app.tables.users import User

MIN_ITEMS = 2
#: The calibration's ``min_shared`` default (:func:`app.style.experts.fit_calibration`).
MIN_SHARED_FOR_CALIBRATION = 3


def icc(ratings: np.ndarray, kind: str = "2,1") -> float:
    """Intraclass correlation of ``ratings`` (n items, k raters), no missing values.

    Parameters
    ----------
    ratings : (n, k) float array
        n >= 2 items, k >= 2 raters.
    kind : {"2,1", "3,1"}

    Returns
    -------
    float
        NaN when undefined (fewer than 2 items or raters, or no variance at all).

    Examples
    --------
    Shrout & Fleiss (1979), Table 2:

    >>> x = np.array([[9, 2, 5, 8], [6, 1, 3, 2], [8, 4, 6, 8],
    ...               [7, 1, 2, 6], [10, 5, 6, 9], [6, 2, 4, 7]], float)
    >>> round(icc(x, "2,1"), 2), round(icc(x, "3,1"), 2)
    (0.29, 0.71)
    """
    x = np.asarray(ratings, dtype=np.float64)
    if x.ndim != 2:
        raise ValueError(f"ratings must be a (n items, k raters) matrix, got shape {x.shape}")
    if np.isnan(x).any():
        raise ValueError("ratings must not contain missing values (NaN)")
    if kind not in ("2,1", "3,1"):
        raise ValueError(f"kind must be '2,1' or '3,1', got {kind!r}")
    n, k = x.shape
    if n < 2 or k < 2:
        return float("nan")
    grand = x.mean()
    ss_rows = k * ((x.mean(axis=1) - grand) ** 2).sum()
    ss_cols = n * ((x.mean(axis=0) - grand) ** 2).sum()
    ss_total = ((x - grand) ** 2).sum()
    ss_err = ss_total - ss_rows - ss_cols
    ms_rows = ss_rows / (n - 1)
    ms_cols = ss_cols / (k - 1)
    ms_err = ss_err / ((n - 1) * (k - 1))
    if kind == "2,1":
        denom = ms_rows + (k - 1) * ms_err + k * (ms_cols - ms_err) / n
    else:
        denom = ms_rows + (k - 1) * ms_err
    if denom <= 1e-12 * max(1.0, ss_total):
        return float("nan")
    return float((ms_rows - ms_err) / denom)


def krippendorff_alpha_interval(data: np.ndarray) -> float:
    """Krippendorff's alpha, interval metric, for ``data`` (raters, items), NaN = missing.

    ``alpha = 1 - D_o / D_e`` over the pairable values (items with at least two ratings).

    Returns
    -------
    float
        NaN when undefined (fewer than two pairable values, or no variation at all).

    Examples
    --------
    Krippendorff (2011), "Computing Krippendorff's alpha-reliability", 4 coders x 12 units:

    >>> nan = np.nan
    >>> d = np.array([[1, 2, 3, 3, 2, 1, 4, 1, 2, nan, nan, nan],
    ...               [1, 2, 3, 3, 2, 2, 4, 1, 2, 5, nan, 3],
    ...               [nan, 3, 3, 3, 2, 3, 4, 2, 2, 5, 1, nan],
    ...               [1, 2, 3, 3, 2, 4, 4, 1, 2, 5, 1, nan]])
    >>> round(krippendorff_alpha_interval(d), 3)
    0.849
    """
    x = np.asarray(data, dtype=np.float64)
    if x.ndim != 2:
        raise ValueError(f"data must be a (raters, items) matrix, got shape {x.shape}")
    observed = ~np.isnan(x)
    m = observed.sum(axis=0)  # ratings per item
    pairable = m >= 2
    if not pairable.any():
        return float("nan")
    values = np.where(observed, x, 0.0)[:, pairable]
    m = m[pairable].astype(np.float64)
    n = m.sum()
    if n < 2:
        return float("nan")
    s1 = values.sum(axis=0)
    s2 = (values**2).sum(axis=0)
    # sum over ordered pairs i != j within an item of (v_i - v_j)^2 = 2 (m s2 - s1^2)
    within = 2.0 * (m * s2 - s1**2)
    d_o = (within / (m - 1.0)).sum() / n
    all_values = values[observed[:, pairable]]
    total_pairs = 2.0 * (n * (all_values**2).sum() - all_values.sum() ** 2)
    d_e = total_pairs / (n * (n - 1.0))
    if d_e <= 1e-12:
        return float("nan")
    return float(1.0 - d_o / d_e)


def complete_block(matrix: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows (items) and columns (raters) of the largest complete block found greedily.

    Parameters
    ----------
    matrix : (n items, k raters) float array, NaN = missing

    Returns
    -------
    rows, cols : int arrays of indices
    """
    x = np.asarray(matrix, dtype=np.float64)
    cols = [c for c in range(x.shape[1]) if (~np.isnan(x[:, c])).any()]

    def complete_rows(cs: list[int]) -> np.ndarray:
        if not cs:
            return np.zeros(0, dtype=int)
        return np.flatnonzero((~np.isnan(x[:, cs])).all(axis=1))

    best = complete_rows(cols)
    while len(cols) > 2:
        trials = [(len(complete_rows([c for c in cols if c != d])), d) for d in cols]
        n_best, drop = max(trials, key=lambda t: (t[0], -t[1]))
        if n_best <= len(best):
            break
        cols = [c for c in cols if c != drop]
        best = complete_rows(cols)
    return best, np.asarray(cols, dtype=int)


def _finite_or_none(value: float) -> float | None:
    return None if value is None or not np.isfinite(value) else round(float(value), 6)


def _factor_stats(matrix: np.ndarray) -> dict[str, Any]:
    """``matrix`` is (items, raters) for one factor, NaN = missing."""
    rated_twice = (~np.isnan(matrix)).sum(axis=1) >= 2
    alpha = krippendorff_alpha_interval(matrix.T) if matrix.size else float("nan")
    rows, cols = complete_block(matrix) if matrix.size else (np.zeros(0, int), np.zeros(0, int))
    value = float("nan")
    if len(rows) >= MIN_ITEMS and len(cols) >= 2:
        value = icc(matrix[np.ix_(rows, cols)], "2,1")
    return {
        "icc": _finite_or_none(value),
        "krippendorff_alpha": _finite_or_none(alpha),
        "n_items": int(rated_twice.sum()),
        "icc_items": int(len(rows)) if len(cols) >= 2 else 0,
        "icc_raters": int(len(cols)) if len(rows) else 0,
    }


def _calibration_of(entry: dict | None, min_shared: int) -> dict[str, Any]:
    """``{"bias": {factor: o}, "scale": {factor: s}, "calibrated", "n_shared"}`` of one expert."""
    if entry is None:
        entry = {"offset": [0.0] * 3, "scale": [1.0] * 3, "n_shared": 0}
    return {
        "bias": {f: round(float(v), 6) for f, v in zip(FACTORS, entry["offset"], strict=True)},
        "scale": {f: round(float(v), 6) for f, v in zip(FACTORS, entry["scale"], strict=True)},
        "n_shared": int(entry["n_shared"]),
        "calibrated": bool(entry["n_shared"] >= min_shared and (
            any(abs(v) > 0 for v in entry["offset"]) or any(v != 1.0 for v in entry["scale"]))),
    }


def agreement_report(session: Session) -> dict[str, Any]:
    """``{"factors": {factor: {icc, krippendorff_alpha, n_items, ...}}, "experts": [...]}``."""
    labels = [
        lb
        for lb in session.scalars(select(Label).where(Label.source == "expert")).all()
        if lb.annotator_id is not None
    ]
    first = [lb for lb in labels if not lb.is_repeat]
    annotators = sorted({lb.annotator_id for lb in labels if lb.annotator_id is not None})
    keys = sorted({lb.item_key for lb in first})
    col = {a: i for i, a in enumerate(annotators)}
    row = {k: i for i, k in enumerate(keys)}
    factors: dict[str, Any] = {}
    for factor in FACTORS:
        matrix = np.full((len(keys), len(annotators)), np.nan)
        for lb in first:
            matrix[row[lb.item_key], col[cast(int, lb.annotator_id)]] = getattr(lb, factor)
        factors[factor] = _factor_stats(matrix)
    names = dict(session.execute(select(User.id, User.name).where(User.id.in_(annotators))).all())
    calibration = combined_efforts(session).calibration
    cal = calibration.to_dict() if calibration is not None else {}
    min_shared = MIN_SHARED_FOR_CALIBRATION
    experts = []
    for a in annotators:
        own_first = {lb.item_key: lb for lb in first if lb.annotator_id == a}
        repeats = [lb for lb in labels if lb.annotator_id == a and lb.is_repeat]
        pairs = [(own_first[r.item_key], r) for r in repeats if r.item_key in own_first]
        retest: dict[str, float | None] = {}
        for factor in FACTORS:
            if len(pairs) < MIN_ITEMS:
                retest[factor] = None
                continue
            x = np.array([[getattr(p, factor), getattr(q, factor)] for p, q in pairs])
            retest[factor] = _finite_or_none(icc(x, "2,1"))
        experts.append(
            {
                "annotator_id": a,
                "name": names.get(a, ""),
                "n_labels": len(own_first),
                "n_repeats": len(pairs),
                "retest": retest,
                **_calibration_of(cal.get(str(a)), min_shared),
            }
        )
    return {"factors": factors, "experts": experts}
