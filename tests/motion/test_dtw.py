"""SSD of eq. 3-5: brute force, an independent library, path validity, batch equals loop."""

from __future__ import annotations

import doctest
import math

import numpy as np
import pytest

from app.motion import dtw
from app.motion.errors import MotionError, ShapeError


def brute_force(X: np.ndarray, Y: np.ndarray) -> tuple[float, np.ndarray]:
    """Eq. 3-5 by the textbook O(Ti Tj) table in plain numpy/Python, and its cost table."""
    C = ((X[:, None, :] - Y[None, :, :]) ** 2).sum(axis=-1)
    Ti, Tj = C.shape
    A = np.full((Ti + 1, Tj + 1), np.inf)
    A[0, 0] = 0.0
    for p in range(1, Ti + 1):
        for q in range(1, Tj + 1):
            A[p, q] = C[p - 1, q - 1] + min(A[p - 1, q], A[p - 1, q - 1], A[p, q - 1])
    return float(A[Ti, Tj]), C


def all_paths_minimum(C: np.ndarray) -> float:
    """Minimum over every eq. 4-5 path by explicit enumeration (tiny cases only)."""
    Ti, Tj = C.shape
    best = np.inf

    def walk(p: int, q: int, acc: float) -> None:
        nonlocal best
        acc += C[p, q]
        if (p, q) == (Ti - 1, Tj - 1):
            best = min(best, acc)
            return
        if p + 1 < Ti:
            walk(p + 1, q, acc)
        if q + 1 < Tj:
            walk(p, q + 1, acc)
        if p + 1 < Ti and q + 1 < Tj:
            walk(p + 1, q + 1, acc)

    walk(0, 0, 0.0)
    return best


def assert_valid_path(path: np.ndarray, Ti: int, Tj: int) -> None:
    assert path.dtype == np.int64 and path.ndim == 2 and path.shape[1] == 2
    assert tuple(path[0]) == (0, 0) and tuple(path[-1]) == (Ti - 1, Tj - 1)  # eq. 4
    steps = {tuple(s) for s in np.diff(path, axis=0).tolist()}
    assert steps <= {(1, 0), (1, 1), (0, 1)}  # eq. 5
    assert max(Ti, Tj) <= len(path) <= Ti + Tj - 1


@pytest.mark.parametrize("seed", range(12))
def test_matches_brute_force_on_small_random_cases(seed):
    rng = np.random.default_rng(seed)
    Ti, Tj, D = rng.integers(1, 14), rng.integers(1, 14), rng.integers(1, 6)
    X = rng.normal(size=(Ti, D))
    Y = rng.normal(size=(Tj, D)) + rng.normal()
    ref, C = brute_force(X, Y)
    assert dtw.ssd(X, Y, normalise=False) == pytest.approx(ref, rel=1e-12, abs=1e-12)
    cost, path = dtw.ssd_path(X, Y, normalise=False)
    assert cost == pytest.approx(ref, rel=1e-12, abs=1e-12)
    assert_valid_path(path, Ti, Tj)
    # the returned path achieves the optimum
    assert C[path[:, 0], path[:, 1]].sum() == pytest.approx(ref, rel=1e-12, abs=1e-12)
    np.testing.assert_allclose(dtw.local_costs(X, Y), C, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("shape", [(1, 1), (1, 5), (5, 1), (2, 3), (4, 4), (6, 3)])
def test_brute_force_is_the_minimum_over_all_paths(shape):
    rng = np.random.default_rng(sum(shape))
    X = rng.normal(size=(shape[0], 2))
    Y = rng.normal(size=(shape[1], 2))
    ref, C = brute_force(X, Y)
    assert ref == pytest.approx(all_paths_minimum(C))
    assert dtw.ssd(X, Y, normalise=False) == pytest.approx(ref)


@pytest.mark.parametrize("seed", range(6))
def test_agrees_with_dtaidistance(seed):
    dtw_ndim = pytest.importorskip("dtaidistance.dtw_ndim")
    rng = np.random.default_rng(100 + seed)
    Ti, Tj = rng.integers(20, 130, size=2)
    X = np.cumsum(rng.normal(size=(Ti, 66)), axis=0)
    Y = np.cumsum(rng.normal(size=(Tj, 66)), axis=0)
    # dtaidistance returns the square root of the summed squared Euclidean costs
    ref = dtw_ndim.distance(X, Y, use_c=True) ** 2
    assert dtw.ssd(X, Y, normalise=False) == pytest.approx(ref, rel=1e-9)
    ref_py = dtw_ndim.distance(X[:30], Y[:25], use_c=False) ** 2
    assert dtw.ssd(X[:30], Y[:25], normalise=False) == pytest.approx(ref_py, rel=1e-9)


def test_self_distance_is_zero_and_path_diagonal():
    rng = np.random.default_rng(3)
    X = 50.0 + rng.normal(size=(80, 66))  # offset: the centring keeps cancellation small
    cost, path = dtw.ssd_path(X, X)
    assert cost == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_array_equal(path, np.stack([np.arange(80)] * 2, axis=1))


def test_time_warped_copy_is_close():
    t = np.linspace(0, 1, 90)
    X = np.stack([np.sin(6 * t), np.cos(4 * t)], axis=1)
    s = t**1.6  # a monotone re-timing
    Y = np.stack([np.sin(6 * s), np.cos(4 * s)], axis=1)
    assert dtw.ssd(X, Y) < 0.05 * np.mean(((X - Y) ** 2).sum(axis=1))


def test_symmetry_and_normalisation():
    rng = np.random.default_rng(4)
    X, Y = rng.normal(size=(30, 4)), rng.normal(size=(47, 4))
    raw = dtw.ssd(X, Y, normalise=False)
    assert dtw.ssd(Y, X, normalise=False) == pytest.approx(raw)
    assert dtw.ssd(X, Y) == pytest.approx(raw * 2 / (30 + 47))
    c1, p1 = dtw.ssd_path(X, Y)
    c2, p2 = dtw.ssd_path(X, Y, normalise=False)
    assert c1 == pytest.approx(dtw.ssd(X, Y)) and c2 == pytest.approx(raw)
    np.testing.assert_array_equal(p1, p2)


def test_normalised_value_does_not_grow_with_length():
    """A fragment and its noisy copy: the same per-frame difference at 40 and 400 frames."""
    rng = np.random.default_rng(5)
    values = []
    for T in (40, 400):
        t = np.linspace(0, 1, T)[:, None]
        X = np.hstack([np.sin(5 * t), np.cos(3 * t)])
        values.append(dtw.ssd(X, X + 0.1 * rng.normal(size=X.shape)))
    assert values[1] == pytest.approx(values[0], rel=0.5)


@pytest.mark.parametrize("normalise", [True, False])
def test_matrix_equals_loop(normalise):
    rng = np.random.default_rng(6)
    seqs = [rng.normal(size=(int(rng.integers(1, 40)), 5)) + k for k in range(9)]
    calls = []
    M = dtw.ssd_matrix(seqs, normalise=normalise, progress=lambda d, t: calls.append((d, t)))
    loop = np.array([[dtw.ssd(a, b, normalise=normalise) for b in seqs] for a in seqs])
    np.testing.assert_allclose(M, loop, rtol=1e-9, atol=1e-9)
    np.testing.assert_array_equal(M, M.T)
    assert np.all(np.diag(M) == 0)
    assert calls and calls[-1] == (36, 36)


def test_matrix_progress_per_row(monkeypatch):
    """Progress after every row of pairs when allowed: increasing, ending at all pairs."""
    rng = np.random.default_rng(7)
    seqs = [rng.normal(size=(int(rng.integers(2, 30)), 3)) for _ in range(7)]
    whole = dtw.ssd_matrix(seqs)
    monkeypatch.setattr(dtw, "PAIRS_PER_REGION_MIN", 1)
    monkeypatch.setattr(dtw, "PROGRESS_STEPS", 1000)
    calls = []
    M = dtw.ssd_matrix(seqs, progress=lambda d, t: calls.append(d))
    np.testing.assert_array_equal(M, whole)
    # one task per fragment but the longest (sorted by length), each completing its pairs
    assert calls == [6, 11, 15, 18, 20, 21]


def test_matrix_lanes_padding_and_partial_groups():
    """Groups of four fragments of very different lengths (padding) and a last group of 1-3."""
    rng = np.random.default_rng(11)
    for n in (2, 3, 5, 6, 9):
        lengths = rng.choice([1, 2, 7, 40, 131], size=n)
        seqs = [np.cumsum(rng.normal(size=(int(T), 66)), axis=0) for T in lengths]
        M = dtw.ssd_matrix(seqs, normalise=False)
        for i in range(n):
            for j in range(i + 1, n):
                ref = brute_force(seqs[i], seqs[j])[0] if lengths[i] * lengths[j] < 400 else (
                    dtw.ssd(seqs[i], seqs[j], normalise=False)
                )
                assert M[i, j] == pytest.approx(ref, rel=1e-12, abs=1e-9)
                assert M[j, i] == M[i, j]


def test_matrix_long_and_short_fragments_match_single_pairs():
    """Fragments longer than a block, mixed with short ones, against the one-pair kernel."""
    rng = np.random.default_rng(8)
    lengths = [700, 3, 1, 130, 520, 64, 2]
    seqs = [np.cumsum(rng.normal(size=(T, 66)), axis=0) for T in lengths]
    M = dtw.ssd_matrix(seqs, normalise=False)
    for i in range(len(seqs)):
        for j in range(i + 1, len(seqs)):
            assert M[i, j] == pytest.approx(dtw.ssd(seqs[i], seqs[j], normalise=False), rel=1e-9)


def test_matrix_of_one_fragment_and_lists():
    assert dtw.ssd_matrix([np.ones((3, 2))]).tolist() == [[0.0]]
    M = dtw.ssd_matrix([[[0.0], [1.0]], [[0.0], [1.0], [1.0]]], normalise=False)
    assert M[0, 1] == 0.0


@pytest.mark.parametrize(
    "X, Y, pattern",
    [
        (np.ones(5), np.ones((5, 1)), "shape"),
        (np.ones((0, 3)), np.ones((4, 3)), "at least one frame"),
        (np.ones((4, 3)), np.ones((4, 2)), "same number of columns"),
        (np.array([[1.0, np.nan]]), np.ones((2, 2)), "non-finite value at frame 0, column 1"),
        ([["a", "b"]], np.ones((2, 2)), "numeric"),
    ],
)
def test_bad_input_raises_shape_error(X, Y, pattern):
    for fn in (dtw.ssd, dtw.ssd_path, dtw.local_costs):
        with pytest.raises(ShapeError, match=pattern):
            fn(X, Y)


def test_bad_matrix_input():
    with pytest.raises(ShapeError, match="at least one"):
        dtw.ssd_matrix([])
    with pytest.raises(ShapeError, match=r"seqs\[1\] has 2 columns"):
        dtw.ssd_matrix([np.ones((3, 3)), np.ones((3, 2))])
    with pytest.raises(MotionError, match=r"seqs\[0\]"):
        dtw.ssd_matrix([np.full((3, 3), np.inf)])


def test_threading_layer_is_not_tbb_by_default():
    # the module puts OpenMP first; workqueue is the fallback where OpenMP is missing
    assert dtw.threading_layer() in {"omp", "workqueue", "tbb"}
    if dtw.numba.config.THREADING_LAYER == "default":
        assert list(dtw.numba.config.THREADING_LAYER_PRIORITY)[0] == "omp"


def test_doctests():
    result = doctest.testmod(dtw)
    assert result.attempted > 0 and result.failed == 0


def test_overflowing_values_are_reported():
    with pytest.raises(ShapeError, match="too large"):
        dtw.ssd([[1e200, 0.0]], [[0.0, 0.0]])
    with pytest.raises(ShapeError, match=r"Y has a non-finite value at frame 1, column 0"):
        dtw.ssd_path(np.zeros((2, 2)), [[0.0, 0.0], [-np.inf, 0.0]])


# --------------------------------------------------------------------------- one-pair kernels
# ``ssd``, ``ssd_path`` and ``local_costs`` run in one numba call each (``_pair_ssd``,
# ``_pair_path``, ``_pair_costs``) with the products of ``_gram_cols``; the earlier kernels
# (numpy centring, ``_gram_rows``, ``_accumulate_rows``, ``_backtrack``) are the reference.
# Tolerance: the two products sum the same D terms in different orders, so they differ by a
# few units in the last place of |x| |y| (measured <= 4e-16 |x| |y|, asserted 1e-13); the
# accumulated costs then agree to 1e-12 relative and the paths exactly.


def old_kernels_ssd_path(X, Y):
    from app.motion import dtw_kernels as k

    X, Y = np.ascontiguousarray(X, dtype=float), np.ascontiguousarray(Y, dtype=float)
    mean = np.concatenate([X, Y]).mean(axis=0)  # centred on the pair's common mean
    Xc, Yc = np.ascontiguousarray(X - mean), np.ascontiguousarray(Y - mean)
    sx, sy = (Xc**2).sum(axis=1), (Yc**2).sum(axis=1)
    A = np.empty((len(X), len(Y)))
    k._gram_rows(Xc, 0, len(X), Yc, 0, len(Y), A)
    k._accumulate_rows(A, 0, sx, sy)
    return float(A[-1, -1]), k._backtrack(A)


@pytest.mark.parametrize(
    "Ti, Tj, D",
    [(1, 1, 1), (1, 7, 3), (7, 1, 3), (2, 2, 4), (3, 5, 5), (4, 9, 66), (5, 3, 7), (8, 13, 66),
     (31, 17, 2), (120, 121, 66), (1, 300, 66), (300, 2, 66)],
)
def test_gram_cols_matches_the_direct_products(Ti, Tj, D):
    from app.motion.dtw_kernels import _gram_cols, _gram_rows

    rng = np.random.default_rng(Ti * 1000 + Tj * 10 + D)
    X, Y = rng.normal(size=(Ti, D)), rng.normal(size=(Tj, D))
    G = np.full((Ti, Tj), np.nan)
    _gram_cols(X, np.ascontiguousarray(Y.T), G)
    ref = np.empty((Ti, Tj))
    _gram_rows(X, 0, Ti, Y, 0, Tj, ref)
    scale = np.linalg.norm(X, axis=1)[:, None] * np.linalg.norm(Y, axis=1)[None, :]
    assert np.all(np.abs(G - ref) <= 1e-13 * scale)
    exact = np.array([[math.fsum(x * y) for y in Y] for x in X])  # correctly rounded sums
    assert np.all(np.abs(G - exact) <= 1e-13 * scale)


def assert_same_as_old_kernels(X, Y):
    ref_cost, ref_path = old_kernels_ssd_path(X, Y)
    cost, path = dtw.ssd_path(X, Y, normalise=False)
    assert cost == pytest.approx(ref_cost, rel=1e-12, abs=1e-12)
    assert dtw.ssd(X, Y, normalise=False) == cost
    np.testing.assert_array_equal(path, ref_path)
    assert_valid_path(path, len(X), len(Y))
    C = dtw.local_costs(X, Y)
    assert C[path[:, 0], path[:, 1]].sum() == pytest.approx(cost, rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("seed", range(8))
def test_one_pair_kernels_equal_the_earlier_ones_on_random_walks(seed):
    rng = np.random.default_rng(200 + seed)
    Ti, Tj = rng.integers(1, 260, size=2)
    D = int(rng.choice([1, 3, 66, 67]))
    X = np.cumsum(rng.normal(size=(Ti, D)), axis=0)
    Y = np.cumsum(rng.normal(size=(Tj, D)), axis=0) + rng.normal()
    assert_same_as_old_kernels(X, Y)


@pytest.mark.parametrize("Ti, Tj", [(1, 1), (1, 500), (500, 1), (2, 400), (399, 3), (4, 250)])
def test_one_pair_kernels_on_very_unequal_lengths(Ti, Tj):
    rng = np.random.default_rng(Ti + 7 * Tj)
    X, Y = rng.normal(size=(Ti, 66)), rng.normal(size=(Tj, 66))
    assert_same_as_old_kernels(X, Y)


def test_one_pair_kernels_on_identical_and_integer_sequences():
    rng = np.random.default_rng(9)
    X = 30.0 + rng.normal(size=(97, 66))
    assert_same_as_old_kernels(X, X)
    cost, path = dtw.ssd_path(X, X)
    assert cost == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_array_equal(path, np.stack([np.arange(97)] * 2, axis=1))
    # small integers: every product and cost is exact, so ties are exact ties
    A = rng.integers(-3, 4, size=(40, 5)).astype(float)
    B = rng.integers(-3, 4, size=(33, 5)).astype(float)
    assert_same_as_old_kernels(A, B)
    assert dtw.ssd(A, B, normalise=False) == brute_force(A, B)[0]


def test_local_costs_cancellation_error_against_the_direct_sum():
    """The product form loses accuracy only by cancellation, which the centring bounds.

    Fragments far from the origin (offset 1e3, unit spread): the direct sums of squares
    and the product form agree to 1e-9 of the mean cost (measured 2e-12).
    """
    rng = np.random.default_rng(10)
    X = 1e3 + rng.normal(size=(50, 66))
    Y = 1e3 + rng.normal(size=(61, 66))
    direct = ((X[:, None, :] - Y[None, :, :]) ** 2).sum(axis=-1)
    C = dtw.local_costs(X, Y)
    assert np.all(C >= 0.0)
    assert np.max(np.abs(C - direct)) <= 1e-9 * direct.mean()


@pytest.mark.realdata
def test_one_pair_kernels_on_bandai_takes(bandai_dir):
    from app.motion import bvh, pose

    names = ["walk_normal_001", "walk_angry_001", "bow_active_001", "dash_happy_001"]
    texts = [(bandai_dir / f"dataset-1_{n}.bvh").read_text() for n in names]
    feats = [pose.content_features(pose.encode(bvh.parse(t))) for t in texts]
    for i in range(len(feats)):
        for j in range(len(feats)):
            assert_same_as_old_kernels(feats[i][::3], feats[j][::2])
    M = dtw.ssd_matrix([f[::3] for f in feats], normalise=False)
    for i in range(len(feats)):
        for j in range(i + 1, len(feats)):
            assert M[i, j] == pytest.approx(
                dtw.ssd(feats[i][::3], feats[j][::3], normalise=False), rel=1e-12
            )
