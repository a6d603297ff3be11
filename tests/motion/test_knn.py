"""Exact K nearest neighbours by SSD (``dtw_neighbours.ssd_neighbours``) against the full matrix."""

import numpy as np
import pytest

from app.motion import dtw, dtw_neighbours
from app.motion.errors import ShapeError


def _fragments(seed: int, n: int, dims: int = 6) -> list[np.ndarray]:
    """Time-warped, perturbed copies of a few random walks (neighbours are meaningful)."""
    rng = np.random.default_rng(seed)
    bases = [np.cumsum(rng.normal(size=(int(T), dims)), axis=0) for T in rng.integers(8, 40, 5)]
    out = []
    for m in range(n):
        b = bases[m % len(bases)]
        T = b.shape[0]
        L = max(1, int(T * rng.uniform(0.7, 1.4)))
        w = np.linspace(0, T - 1, L) ** 1.0 * rng.uniform(0.9, 1.0)
        Y = np.stack([np.interp(w, np.arange(T), b[:, d]) for d in range(dims)], axis=1)
        out.append(Y + rng.normal(scale=0.3, size=Y.shape))
    out.append(rng.normal(size=(1, dims)))  # one-frame fragments take the Ti == 1 bound
    out.append(rng.normal(size=(2, dims)))
    return out


def _exhaustive(seqs, k, normalise=True):
    M = dtw.ssd_matrix(seqs, normalise=normalise)
    np.fill_diagonal(M, np.inf)
    idx = np.array([np.lexsort((np.arange(len(seqs)), M[i]))[:k] for i in range(len(seqs))])
    return idx, np.take_along_axis(M, idx, axis=1)


@pytest.mark.parametrize("normalise", [True, False])
@pytest.mark.parametrize("k", [1, 4])
def test_same_neighbours_as_exhaustive(k, normalise):
    seqs = _fragments(11, 40)
    idx, dist = dtw_neighbours.ssd_neighbours(seqs, k, normalise=normalise)
    ref_idx, ref_dist = _exhaustive(seqs, k, normalise)
    np.testing.assert_array_equal(idx, ref_idx)
    np.testing.assert_allclose(dist, ref_dist, rtol=1e-9)


def test_pruning_skips_most_pairs_and_is_deterministic():
    seqs = _fragments(12, 60)
    idx, dist, stats = dtw_neighbours.ssd_neighbours(seqs, 3, return_stats=True)
    assert stats[:, 5].mean() < 0.5 * (len(seqs) - 1)  # exact DPs started per row
    idx2, dist2 = dtw_neighbours.ssd_neighbours(seqs, 3)
    np.testing.assert_array_equal(idx, idx2)
    np.testing.assert_array_equal(dist, dist2)


def test_rows_are_independent_of_the_split():
    seqs = _fragments(13, 30)
    idx, dist = dtw_neighbours.ssd_neighbours(seqs, 5)
    calls = []
    part_idx, part_dist = dtw_neighbours.ssd_neighbours(
        seqs, 5, rows=[29, 3, 17], progress=lambda d, t: calls.append((d, t))
    )
    np.testing.assert_array_equal(part_idx, idx[[29, 3, 17]])
    np.testing.assert_array_equal(part_dist, dist[[29, 3, 17]])
    assert calls[-1] == (3, 3)


def test_ties_broken_by_index():
    X = np.arange(12.0).reshape(6, 2)
    seqs = [X, X.copy(), X.copy(), X + 5.0]
    idx, dist = dtw_neighbours.ssd_neighbours(seqs, 2)
    assert idx.tolist() == [[1, 2], [0, 2], [0, 1], [0, 1]]
    assert dist[0].tolist() == [0.0, 0.0]


def test_bad_input():
    seqs = [np.ones((3, 2)), np.ones((4, 2))]
    with pytest.raises(ShapeError, match="k must be"):
        dtw_neighbours.ssd_neighbours(seqs, 2)
    with pytest.raises(ShapeError, match="rows must be"):
        dtw_neighbours.ssd_neighbours(seqs, 1, rows=[2])
    with pytest.raises(ShapeError, match="at least two"):
        dtw_neighbours.ssd_neighbours(seqs[:1], 1)
