"""The learned content metric: style directions shrink, content directions stay."""

from __future__ import annotations

import numpy as np
import pytest

from app.motion.content_metric import aligned_scatter, can_learn, learn_content_metric
from app.motion.dtw import ssd
from app.motion.errors import ShapeError

D = 6


def _fragment(content: int, style: np.ndarray, rng, n: int) -> np.ndarray:
    """Dims 0-1 trace the content's shape (small); dims 2-5 hold the style's posture
    offset (large) plus noise."""
    t = np.linspace(0.0, 1.0, n)
    X = np.zeros((n, D))
    X[:, 0] = 0.5 * np.sin(2 * np.pi * t * (1 + content))
    X[:, 1] = 0.5 * np.cos(2 * np.pi * t) * (1 if content == 0 else -1)
    X[:, 2:] = style + 0.05 * rng.standard_normal((n, D - 2))
    return X


@pytest.fixture(scope="module")
def corpus():
    rng = np.random.default_rng(3)
    styles = [3.0 * rng.standard_normal(D - 2) for _ in range(8)]
    feats, labels, style_of = [], [], []
    for s, style in enumerate(styles):
        for content in (0, 1):
            feats.append(_fragment(content, style, rng, int(rng.integers(40, 70))))
            labels.append(f"c{content}")
            style_of.append(s)
    return feats, np.array(labels), np.array(style_of)


def _nearest_neighbour_accuracy(feats, labels, T) -> float:
    Z = [X @ T for X in feats]
    right = 0
    for i in range(len(Z)):
        d = [np.inf if j == i else ssd(Z[i], Z[j]) for j in range(len(Z))]
        right += labels[int(np.argmin(d))] == labels[i]
    return right / len(Z)


def test_metric_matches_content_across_styles(corpus):
    feats, labels, _ = corpus
    plain = _nearest_neighbour_accuracy(feats, labels, np.eye(D))
    T = learn_content_metric(feats[:12], labels[:12])  # learnt on 6 styles
    learned = _nearest_neighbour_accuracy(feats, labels, T)
    assert plain < 0.5  # the style offsets dominate: neighbours share a style
    assert learned == 1.0


def test_style_directions_are_shrunk(corpus):
    feats, labels, _ = corpus
    T = learn_content_metric(feats, labels)
    gain = np.linalg.norm(T, axis=1)  # how much a unit step along each input dim costs
    assert gain[:2].min() > 5 * gain[2:].max()


def test_scatter_splits_same_and_other_content(corpus):
    feats, labels, _ = corpus
    W, B = aligned_scatter(feats, labels)
    assert W.shape == B.shape == (D, D)
    np.testing.assert_allclose(W, W.T)
    assert np.all(np.linalg.eigvalsh(W) >= -1e-12)
    # contents differ along dims 0-1 more than the same content does
    assert B[0, 0] + B[1, 1] > 2 * (W[0, 0] + W[1, 1])


def test_deterministic_for_a_seed(corpus):
    feats, labels, _ = corpus
    a = learn_content_metric(feats, labels, pairs_per_fragment=2, seed=5)
    b = learn_content_metric(feats, labels, pairs_per_fragment=2, seed=5)
    np.testing.assert_array_equal(a, b)
    assert np.isfinite(a).all()


def test_can_learn():
    assert can_learn(["a", "a", "b"])
    assert not can_learn(["a", "b", "c"])  # no content twice: no within-content pair
    assert not can_learn(["a", "a"])  # one content: no between-content pair
    assert can_learn([1, 1, 2])


@pytest.mark.parametrize(
    ("labels", "kwargs", "match"),
    [
        (["a", "a", "a"], {}, "at least two contents"),
        (["a", "b", "a", "b"], {}, "3 fragments but 4"),
        (["a", "b", "a"], {"regularisation": -1.0}, "regularisation"),
        (["a", "b", "a"], {"pairs_per_fragment": 0}, "pairs_per_fragment"),
    ],
)
def test_validation(labels, kwargs, match):
    rng = np.random.default_rng(0)
    feats = [rng.standard_normal((10, 3)) for _ in range(3)]
    with pytest.raises(ShapeError, match=match):
        learn_content_metric(feats, labels, **kwargs)
