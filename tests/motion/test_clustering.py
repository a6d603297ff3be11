"""Content groups from SSD matrices: synthetic groups, helpers, and real Bandai takes."""

from __future__ import annotations

import doctest

import numpy as np
import pytest

from app.motion import bvh, clustering, dtw, pose
from app.motion.clustering import (
    cluster_by_ssd,
    content_neighbours,
    matching_features,
    matching_threshold,
    medoids,
    silhouette,
)
from app.motion.errors import ShapeError


def purity(labels, truth) -> float:
    labels, truth = np.asarray(labels), np.asarray(truth)
    hits = 0
    for c in np.unique(labels):
        _, counts = np.unique(truth[labels == c], return_counts=True)
        hits += counts.max()
    return hits / len(truth)


def warped_groups(n_groups: int = 4, per_group: int = 6, seed: int = 0):
    """Fragments of a few contents, each take re-timed, rescaled in length and noisy."""
    rng = np.random.default_rng(seed)
    protos = []
    for _ in range(n_groups):
        freqs = rng.uniform(0.5, 3, size=8)
        phase = rng.uniform(0, 2 * np.pi, size=8)
        protos.append((freqs, phase))
    seqs, truth = [], []
    for g, (freqs, phase) in enumerate(protos):
        for _ in range(per_group):
            T = int(rng.integers(40, 90))
            u = np.linspace(0, 1, T) ** rng.uniform(0.7, 1.4)  # a different timing per take
            X = np.sin(2 * np.pi * freqs * u[:, None] + phase)
            seqs.append(X + 0.1 * rng.normal(size=X.shape))
            truth.append(g)
    return seqs, np.array(truth)


@pytest.fixture(scope="module")
def synthetic():
    seqs, truth = warped_groups()
    return dtw.ssd_matrix(seqs), truth


def test_recovers_time_warped_groups(synthetic):
    D, truth = synthetic
    labels = cluster_by_ssd(D, 4)
    assert purity(labels, truth) == 1.0
    assert labels.dtype == np.int64 and labels[0] == 0  # numbered by first appearance


def test_chooses_the_number_of_groups(synthetic):
    D, truth = synthetic
    labels = cluster_by_ssd(D)
    assert len(np.unique(labels)) == 4
    assert purity(labels, truth) == 1.0


def test_deterministic_for_a_seed(synthetic):
    D, _ = synthetic
    np.testing.assert_array_equal(cluster_by_ssd(D, 3, seed=5), cluster_by_ssd(D, 3, seed=5))


def test_edge_cases():
    assert cluster_by_ssd([[0.0]]).tolist() == [0]
    assert cluster_by_ssd([[0, 1], [1, 0]]).tolist() == [0, 0]
    assert cluster_by_ssd(np.zeros((4, 4)), 1).tolist() == [0, 0, 0, 0]
    D = np.array([[0, 1, 5], [1, 0, 5], [5, 5, 0]], dtype=float)
    assert cluster_by_ssd(D, 3).tolist() == [0, 1, 2]


@pytest.mark.parametrize(
    "D, k, pattern",
    [
        (np.ones((2, 3)), None, "shape"),
        ([[0, np.nan], [np.nan, 0]], None, "non-finite"),
        ([[0, 1], [2, 0]], None, "symmetric"),
        ([[0, -1], [-1, 0]], None, "non-negative"),
        (np.zeros((3, 3)), 4, "n_clusters"),
        (np.zeros((3, 3)), 1.5, "n_clusters"),
    ],
)
def test_bad_input(D, k, pattern):
    with pytest.raises(ShapeError, match=pattern):
        cluster_by_ssd(D, k)


def test_silhouette_matches_scikit_learn():
    metrics = pytest.importorskip("sklearn.metrics")
    rng = np.random.default_rng(1)
    X = rng.normal(size=(40, 3))
    D = np.sqrt(((X[:, None] - X[None]) ** 2).sum(-1))
    for k in (2, 3, 5):
        labels = rng.integers(0, k, size=40)
        ref = metrics.silhouette_score(D, labels, metric="precomputed")
        assert silhouette(D, labels) == pytest.approx(ref)
    assert silhouette(D, np.zeros(40, dtype=int)) == 0.0


def test_medoids_and_neighbours(synthetic):
    D, truth = synthetic
    labels = cluster_by_ssd(D, 4)
    med = medoids(D, labels)
    assert med.shape == (4,)
    for c, m in enumerate(med):
        members = np.flatnonzero(labels == c)
        assert m in members
        assert D[m, members].sum() == pytest.approx(D[np.ix_(members, members)].sum(1).min())
    nb = content_neighbours(D, 0, 5)
    assert 0 not in nb and len(set(nb.tolist())) == 5
    assert np.all(np.diff(D[0, nb]) >= 0)
    assert set(nb.tolist()) == set(np.flatnonzero(truth == truth[0]).tolist()) - {0}
    assert content_neighbours(D, 3, 0).shape == (0,)
    with pytest.raises(ShapeError, match="k must"):
        content_neighbours(D, 0, len(D))
    with pytest.raises(ShapeError, match="fragment index"):
        content_neighbours(D, -1, 2)


def test_matching_threshold_separates_groups(synthetic):
    D, truth = synthetic
    labels = cluster_by_ssd(D, 4)
    thr = matching_threshold(D, labels)
    same = D[(truth[:, None] == truth[None, :]) & ~np.eye(len(D), dtype=bool)]
    other = D[truth[:, None] != truth[None, :]]
    assert np.mean(same < thr) > 0.9 and np.all(other > thr)
    with pytest.raises(ShapeError, match="two groups"):
        matching_threshold(D, np.zeros(len(D), dtype=int))


def test_doctests():
    result = doctest.testmod(clustering)
    assert result.attempted > 0 and result.failed == 0


# --------------------------------------------------------------------------- real takes

CONTENTS = ("walk", "bow", "bye", "byebye", "guide")
#: 12 of the 15 styles (musical, giant and chimpira left out: the most theatrical ones)
STYLES = (
    "normal", "happy", "sad", "angry", "proud", "not-confident",
    "masculinity", "feminine", "childish", "old", "tired", "active",
)  # fmt: skip


@pytest.fixture(scope="module")
def bandai_takes(bandai_dir):
    poses, truth = [], []
    for c in CONTENTS:
        for s in STYLES:
            text = (bandai_dir / f"dataset-1_{c}_{s}_001.bvh").read_text()
            poses.append(pose.encode(bvh.parse(text)))
            truth.append(c)
    return poses, np.array(truth)


@pytest.fixture(scope="module")
def bandai_ssd(bandai_takes):
    poses, truth = bandai_takes
    return dtw.ssd_matrix(matching_features(poses)), truth


def nearest_neighbour_accuracy(D, truth) -> float:
    Dn = D + np.diag(np.full(len(D), np.inf))
    return float(np.mean(truth[Dn.argmin(axis=1)] == truth))


@pytest.mark.realdata
@pytest.mark.slow
def test_bandai_content_matching_measured_figures(bandai_ssd, bandai_takes):
    """Whole takes, 5 contents x 12 styles. Measured: 1-NN accuracy 0.87, purity 0.70 with
    5 groups (raw exponential maps: 0.70 and 0.48)."""
    D, truth = bandai_ssd
    assert D.shape == (60, 60)
    assert nearest_neighbour_accuracy(D, truth) >= 0.8
    assert purity(cluster_by_ssd(D, 5), truth) >= 0.65
    # walks and bows are recovered as groups of their own
    labels = cluster_by_ssd(D, 5)
    for content in ("walk", "bow"):
        members = labels[truth == content]
        assert np.bincount(members).max() >= 10
    # the standardised features beat the raw exponential maps
    poses, _ = bandai_takes
    raw = dtw.ssd_matrix([pose.content_features(P) for P in poses])
    assert purity(cluster_by_ssd(D, 5), truth) > purity(cluster_by_ssd(raw, 5), truth) + 0.1


@pytest.mark.realdata
@pytest.mark.slow
@pytest.mark.xfail(
    strict=True,
    reason="target purity 0.9 not reached on whole Bandai takes: bye, byebye and guide "
    "(all one- or two-arm gestures) mix across styles; measured 0.70 (alternative "
    "representations at most 0.80, see the app.motion.clustering notes)",
)
def test_bandai_content_purity_target(bandai_ssd):
    D, truth = bandai_ssd
    assert purity(cluster_by_ssd(D, 5), truth) >= 0.9
