"""Combining the labels of several experts.

By default the labels an item received are averaged. Optionally (``calibrate=True``) each
expert's use of the scale is modelled, per factor, as

    y_{a,i} = s_a * t_i + o_a + noise

(t_i the item's latent Effort, s_a > 0 the expert's scale, o_a the offset), estimated by
alternating least squares on the items that two or more experts labelled, with the mean
offset fixed at 0 and the mean log scale at 0 (the panel as a whole defines the scale).
Each label is corrected to ``(y - o_a) / s_a`` before averaging. Experts with fewer than
``min_shared`` shared items are left uncorrected. ``tests/style/test_experts.py``
measures when this helps (simulated experts with offsets and gains).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from app.motion.errors import ShapeError
from app.style.vocabulary import EFFORT_RANGE

__all__ = ["ExpertCalibration", "fit_calibration", "combine_labels"]

SCALE_BOUNDS = (0.25, 4.0)


@dataclass(frozen=True)
class ExpertCalibration:
    """Per-expert offset and scale, per factor.

    Attributes
    ----------
    annotators : list[str]
    offset : (A, 3) float64
    scale : (A, 3) float64
    n_shared : (A,) int
        Items each expert shares with another expert.
    """

    annotators: list
    offset: np.ndarray
    scale: np.ndarray
    n_shared: np.ndarray

    def correct(self, annotators: Sequence[str], E) -> np.ndarray:
        """Corrected labels ``(y - o_a) / s_a`` (n, 3), clipped to [-3, 3]."""
        idx = {a: k for k, a in enumerate(self.annotators)}
        E = np.asarray(E, dtype=np.float64)
        out = E.copy()
        for r, a in enumerate(annotators):
            k = idx.get(a)
            if k is not None:
                out[r] = (E[r] - self.offset[k]) / self.scale[k]
        return np.clip(out, *EFFORT_RANGE)

    def to_dict(self) -> dict:
        return {
            a: {
                "offset": self.offset[k].tolist(),
                "scale": self.scale[k].tolist(),
                "n_shared": int(self.n_shared[k]),
            }
            for k, a in enumerate(self.annotators)
        }


def _check(items, annotators, E):
    E = np.asarray(E, dtype=np.float64).reshape(-1, 3) if len(items) else np.zeros((0, 3))
    if not (len(items) == len(annotators) == len(E)):
        raise ShapeError(
            f"items, annotators and E must have the same length, got "
            f"{len(items)}, {len(annotators)}, {len(E)}"
        )
    if not np.all(np.isfinite(E)):
        raise ShapeError("labels must be finite")
    return [str(i) for i in items], [str(a) for a in annotators], E


def fit_calibration(
    items: Sequence[str], annotators: Sequence[str], E, *, min_shared: int = 3, n_iter: int = 50
) -> ExpertCalibration:
    """Estimate each expert's offset and scale from items labelled by several experts.

    Parameters
    ----------
    items, annotators : sequences of str, length n
        Item id and annotator name of each label.
    E : (n, 3) array_like
        The labels.
    min_shared : int
        Experts with fewer shared items keep offset 0 and scale 1.
    n_iter : int
        Alternating least-squares iterations.
    """
    items, annotators, E = _check(items, annotators, E)
    names = sorted(set(annotators))
    A = len(names)
    offset = np.zeros((A, 3))
    scale = np.ones((A, 3))
    a_idx = np.array([names.index(a) for a in annotators], dtype=np.int64)
    by_item: dict[str, set] = {}
    for it, a in zip(items, annotators, strict=True):
        by_item.setdefault(it, set()).add(a)
    shared_items = sorted(i for i, s in by_item.items() if len(s) >= 2)
    n_shared = np.zeros(A, dtype=np.int64)
    for it in shared_items:
        for a in by_item[it]:
            n_shared[names.index(a)] += 1
    active = n_shared >= min_shared
    if active.sum() < 2:
        return ExpertCalibration(names, offset, scale, n_shared)
    it_list = {it: k for k, it in enumerate(shared_items)}
    mask = np.array([(it in it_list) and active[a] for it, a in zip(items, a_idx, strict=True)])
    ii = np.array([it_list[it] for it, m in zip(items, mask, strict=True) if m], dtype=np.int64)
    aa = a_idx[mask]
    Y = E[mask]
    n_items = len(shared_items)
    for _ in range(n_iter):
        # latent item values, least squares given offsets and scales
        s, o = scale[aa], offset[aa]
        num = np.zeros((n_items, 3))
        den = np.zeros((n_items, 3))
        np.add.at(num, ii, s * (Y - o))
        np.add.at(den, ii, s * s)
        t = num / np.maximum(den, 1e-12)
        # per-expert regression of its labels on the latent values
        for a in np.flatnonzero(active):
            r = aa == a
            tx, ty = t[ii[r]], Y[r]
            tm, ym = tx.mean(0), ty.mean(0)
            var = ((tx - tm) ** 2).mean(0)
            cov = ((tx - tm) * (ty - ym)).mean(0)
            sa = np.where(var > 1e-9, cov / np.maximum(var, 1e-12), 1.0)
            scale[a] = np.clip(sa, *SCALE_BOUNDS)
            offset[a] = ym - scale[a] * tm
        # identifiability: mean offset 0 and mean log scale 0 over the active experts
        g = np.exp(np.log(scale[active]).mean(0))
        scale[active] /= g
        offset[active] -= offset[active].mean(0)
    return ExpertCalibration(names, offset, scale, n_shared)


def combine_labels(
    items: Sequence[str],
    annotators: Sequence[str],
    E,
    *,
    calibrate: bool = False,
    min_shared: int = 3,
) -> tuple[list, np.ndarray, ExpertCalibration | None]:
    """One Effort value per item: the mean of its labels (optionally calibrated first).

    Parameters
    ----------
    items, annotators : sequences of str, length n
    E : (n, 3) array_like
    calibrate : bool
        Remove per-expert offsets and scales first (see :func:`fit_calibration`).

    Returns
    -------
    unique_items : list[str]
        In order of first appearance.
    E_items : (m, 3) float64
    calibration : ExpertCalibration or None

    Examples
    --------
    >>> items, E, _ = combine_labels(["a", "b", "a"], ["x", "x", "y"],
    ...                              [[1, 2, 3], [0, 0, 0], [3, 2, 1]])
    >>> items, E.tolist()
    (['a', 'b'], [[2.0, 2.0, 2.0], [0.0, 0.0, 0.0]])
    """
    items, annotators, E = _check(items, annotators, E)
    cal = None
    if calibrate and len(items):
        cal = fit_calibration(items, annotators, E, min_shared=min_shared)
        E = cal.correct(annotators, E)
    order: dict[str, int] = {}
    for it in items:
        order.setdefault(it, len(order))
    idx = np.array([order[it] for it in items], dtype=np.int64)
    total = np.zeros((len(order), 3))
    count = np.zeros(len(order))
    np.add.at(total, idx, E)
    np.add.at(count, idx, 1.0)
    return list(order), total / np.maximum(count, 1.0)[:, None], cal
