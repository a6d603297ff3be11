"""Agreement statistics against published and hand-computed values."""

from __future__ import annotations

import numpy as np
import pytest

from app.services.agreement import complete_block, icc, krippendorff_alpha_interval

nan = np.nan

SHROUT_FLEISS = np.array(
    [[9, 2, 5, 8], [6, 1, 3, 2], [8, 4, 6, 8], [7, 1, 2, 6], [10, 5, 6, 9], [6, 2, 4, 7]],
    dtype=float,
)


def test_icc_shrout_fleiss_table():
    assert icc(SHROUT_FLEISS, "2,1") == pytest.approx(0.2898, abs=5e-4)
    assert icc(SHROUT_FLEISS, "3,1") == pytest.approx(0.7148, abs=5e-4)


def test_icc_hand_computed_two_by_three():
    # items x raters [[1, 2], [3, 3], [5, 4]]: grand mean 3, row means 1.5, 3, 4.5,
    # column means 3, 3 -> SSR = 2 * (2.25 + 0 + 2.25) = 9, SSC = 0, SST = 4+1+0+0+4+1 = 10,
    # SSE = 1; MSR = 4.5, MSC = 0, MSE = 0.5.
    # ICC(2,1) = (4.5 - 0.5) / (4.5 + 0.5 + 2 (0 - 0.5) / 3) = 4 / (5 - 1/3) = 6/7
    # ICC(3,1) = 4 / 5
    x = np.array([[1, 2], [3, 3], [5, 4]], dtype=float)
    assert icc(x, "2,1") == pytest.approx(6 / 7)
    assert icc(x, "3,1") == pytest.approx(0.8)


def test_icc_perfect_and_degenerate():
    x = np.array([[1, 1], [2, 2], [-3, -3]], dtype=float)
    assert icc(x) == pytest.approx(1.0)
    assert np.isnan(icc(np.ones((4, 3))))
    assert np.isnan(icc(np.ones((1, 3))))
    with pytest.raises(ValueError, match="missing"):
        icc(np.array([[1, nan], [2, 3]]))
    with pytest.raises(ValueError, match="kind"):
        icc(SHROUT_FLEISS, "1,1")


def test_krippendorff_published_example():
    d = np.array(
        [
            [1, 2, 3, 3, 2, 1, 4, 1, 2, nan, nan, nan],
            [1, 2, 3, 3, 2, 2, 4, 1, 2, 5, nan, 3],
            [nan, 3, 3, 3, 2, 3, 4, 2, 2, 5, 1, nan],
            [1, 2, 3, 3, 2, 4, 4, 1, 2, 5, 1, nan],
        ]
    )
    assert krippendorff_alpha_interval(d) == pytest.approx(0.849, abs=5e-4)


def test_krippendorff_hand_computed():
    # two raters, three items: (1, 2), (3, 3), (5, 4) -> values 1 2 3 3 5 4, n = 6.
    # D_o = (1/n) sum_u 1/(m_u - 1) sum_{i != j} (v_i - v_j)^2 = (2*1 + 0 + 2*1) / 6 = 2/3.
    # D_e = sum over ordered pairs of all values / (n (n - 1));
    # sum_{i != j} (v_i - v_j)^2 = 2 (n sum v^2 - (sum v)^2) = 2 (6 * 64 - 324) = 120,
    # D_e = 120 / 30 = 4, alpha = 1 - (2/3) / 4 = 5/6.
    d = np.array([[1, 3, 5], [2, 3, 4]], dtype=float)
    assert krippendorff_alpha_interval(d) == pytest.approx(5 / 6)


def test_krippendorff_ignores_unpairable_and_handles_degenerate():
    base = np.array([[1, 3, 5], [2, 3, 4]], dtype=float)
    extra = np.hstack([base, [[7.0], [nan]]])  # an item with one rating is not pairable
    assert krippendorff_alpha_interval(extra) == pytest.approx(5 / 6)
    assert np.isnan(krippendorff_alpha_interval(np.array([[1.0, nan], [nan, 2.0]])))
    assert np.isnan(krippendorff_alpha_interval(np.full((2, 3), 2.0)))
    assert krippendorff_alpha_interval(np.array([[1.0, 2, 3], [1, 2, 3]])) == pytest.approx(1.0)


def test_complete_block_drops_the_rater_with_other_items():
    m = np.array(
        [[1, 1, nan], [2, 2, nan], [3, 3, nan], [nan, nan, 1], [4, nan, 4]], dtype=float
    )
    rows, cols = complete_block(m)
    assert list(cols) == [0, 1]
    assert list(rows) == [0, 1, 2]
