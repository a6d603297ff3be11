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


def test_same_neighbours_when_the_bounds_keep_fewer_dimensions_than_the_frames():
    # 24 values a frame: the bounds use the first REDUCED_DIMS principal coordinates only
    assert dtw_neighbours.REDUCED_DIMS < 24
    seqs = _fragments(14, 50, dims=24)
    idx, dist, stats = dtw_neighbours.ssd_neighbours(seqs, 3, return_stats=True)
    ref_idx, ref_dist = _exhaustive(seqs, 3)
    np.testing.assert_array_equal(idx, ref_idx)
    np.testing.assert_allclose(dist, ref_dist, rtol=1e-9)
    assert stats[:, 1].sum() > 0  # the box bounds did skip candidates


def test_same_neighbours_for_near_duplicates_far_from_the_mean():
    # the reduced DP forms its costs as |a|^2 + |b|^2 - 2 a.b: two groups of near-copies far
    # from the common mean make that form round the most (costs small against the norms)
    rng = np.random.default_rng(15)
    base = np.cumsum(rng.normal(size=(20, 24)), axis=0)
    seqs = [base + sign * 30.0 + rng.normal(scale=1e-3, size=base.shape)
            for sign in (1.0, -1.0) for _ in range(12)]
    idx, dist, stats = dtw_neighbours.ssd_neighbours(seqs, 3, return_stats=True)
    ref_idx, ref_dist = _exhaustive(seqs, 3)
    np.testing.assert_array_equal(idx, ref_idx)
    # both products round by about 1e-16 of the norms, here some 1e-7 of the SSDs
    np.testing.assert_allclose(dist, ref_dist, rtol=1e-6)
    assert stats[:, 3].sum() > 0  # reduced DPs ran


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


def _two_groups(seed: int, n: int):
    """Warped, noisy copies of two different random walks, alternating."""
    rng = np.random.default_rng(seed)
    bases = [np.cumsum(rng.normal(size=(30, 4)), axis=0) + 40.0 * g for g in range(2)]
    seqs = []
    for m in range(n):
        b = bases[m % 2]
        L = int(rng.integers(22, 40))
        w = np.linspace(0, b.shape[0] - 1, L)
        Y = np.stack([np.interp(w, np.arange(b.shape[0]), b[:, d]) for d in range(4)], axis=1)
        seqs.append(Y + rng.normal(scale=0.2, size=Y.shape))
    return seqs


def _exhaustive_to(data_seqs, queries, k, normalise):
    """The k fragments of least SSD to each query, ties by index, from every pair."""
    M = np.array([[dtw.ssd(q, s, normalise=normalise) for s in data_seqs] for q in queries])
    idx = np.array([np.lexsort((np.arange(len(data_seqs)), row))[:k] for row in M])
    return idx, np.take_along_axis(M, idx, axis=1)


@pytest.mark.parametrize("normalise", [True, False])
@pytest.mark.parametrize("dims", [6, 24])  # 24: the bounds keep fewer dimensions
def test_nearest_fragments_to_other_sequences_are_the_exhaustive_ones(normalise, dims):
    seqs = _fragments(5, 36, dims)
    queries = _fragments(6, 14, dims)  # warped copies of other walks, and 1-2 frames
    data = dtw_neighbours.prepare_neighbours(seqs)
    idx, dist = dtw_neighbours.nearest_fragments(data, queries, 5, normalise=normalise)
    ref_idx, ref_dist = _exhaustive_to(seqs, queries, 5, normalise)
    np.testing.assert_array_equal(idx, ref_idx)
    np.testing.assert_allclose(dist, ref_dist, rtol=1e-9)
    # the same search through the prepared queries, and all of the fragments
    queried = dtw_neighbours.prepare_queries(data, queries)
    every = dtw_neighbours.nearest_fragments(data, queried, len(seqs), normalise=normalise)[0]
    np.testing.assert_array_equal(every, _exhaustive_to(seqs, queries, len(seqs), normalise)[0])


def test_nearest_fragments_reject_bad_input():
    seqs = _fragments(5, 12)
    data = dtw_neighbours.prepare_neighbours(seqs)
    with pytest.raises(ShapeError, match="columns"):
        dtw_neighbours.nearest_fragments(data, [np.zeros((4, 5))], 2)
    with pytest.raises(ShapeError, match="k must be"):
        dtw_neighbours.nearest_fragments(data, [seqs[0]], len(seqs) + 1)
    with pytest.raises(ShapeError):
        dtw_neighbours.nearest_fragments(data, [np.full((3, 6), np.nan)], 2)


def test_graph_edges_are_the_symmetrised_neighbours():
    from app.motion.graph_clustering import graph_edges

    seqs = _fragments(14, 25)
    idx, dist = dtw_neighbours.ssd_neighbours(seqs, 3)
    a, b, w = graph_edges(idx, dist)
    assert np.all(a < b)
    assert len(set(zip(a.tolist(), b.tolist(), strict=True))) == a.size  # unique
    assert np.all(np.diff(w) >= 0)  # shortest first
    want = {tuple(sorted((r, int(c)))) for r in range(len(seqs)) for c in idx[r]}
    assert set(zip(a.tolist(), b.tolist(), strict=True)) == want
    M = dtw.ssd_matrix(seqs)
    np.testing.assert_allclose(w, M[a, b], rtol=1e-9)


def test_graph_clusters_find_separated_groups_and_their_medoids():
    from app.motion.graph_clustering import graph_clusters, graph_content_groups, graph_medoids

    seqs = _two_groups(15, 24)
    truth = np.arange(24) % 2
    idx, dist = dtw_neighbours.ssd_neighbours(seqs, 4)
    labels = graph_clusters(idx, dist, n_clusters=2)
    assert labels.tolist() == truth.tolist()
    mutual = graph_clusters(idx, dist)  # components of the mutual graph never mix groups
    for c in np.unique(mutual):
        assert np.unique(truth[mutual == c]).size == 1
    med = graph_medoids(idx, dist, labels)
    assert [labels[m] for m in med] == [0, 1]
    # named fragments by name, unnamed ones on the graph among themselves
    actions = ["walk" if r < 4 else None for r in range(24)]
    groups = graph_content_groups(actions, idx, dist, n_clusters=2)
    assert set(groups[:4].tolist()) == {0}
    assert 0 not in groups[4:]
    for c in np.unique(groups[4:]):
        assert np.unique(truth[4:][groups[4:] == c]).size == 1
    assert np.unique(groups[4:]).size == 2


def test_graph_functions_reject_bad_input():
    from app.motion.graph_clustering import graph_clusters, graph_edges

    with pytest.raises(ShapeError, match="shape"):
        graph_edges(np.zeros((3, 2), dtype=int), np.zeros((3, 1)))
    with pytest.raises(ShapeError, match="indices"):
        graph_edges(np.array([[1], [3]]), np.ones((2, 1)))
    with pytest.raises(ShapeError, match="n_clusters"):
        graph_clusters(np.array([[1], [0]]), np.ones((2, 1)), n_clusters=3)
