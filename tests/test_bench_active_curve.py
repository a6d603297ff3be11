"""The active-vs-random learning-curve bench: its helpers, and a --quick run on Bandai."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bench import bench_active_curve as bench


def test_labels_to_reach_interpolates_the_first_crossing():
    n = [10, 20, 30, 40]
    assert bench.labels_to_reach(n, [0.5, 0.3, 0.2, 0.1], 0.25) == pytest.approx(25.0)
    assert bench.labels_to_reach(n, [0.5, 0.3, 0.2, 0.1], 0.6) == 10.0
    assert bench.labels_to_reach(n, [0.5, 0.3, 0.2, 0.15], 0.1) is None


def test_wilcoxon_p_of_paired_differences():
    assert bench.wilcoxon_p(np.zeros(10)) is None
    assert bench.wilcoxon_p([-0.1]) is None
    assert bench.wilcoxon_p(-np.arange(1, 11) / 10) == pytest.approx(2 / 2**10)  # all one sign
    assert bench.wilcoxon_p([-0.1, 0.1, -0.2, 0.2, -0.3, 0.3]) == pytest.approx(1.0)


@pytest.mark.realdata
@pytest.mark.slow
def test_quick_run_prints_both_raters_and_writes_the_curves(bandai_dir, tmp_path, capsys):
    assert bench.main(["--quick", "--data", str(bandai_dir), "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    for name in ("simulated", "nonlinear"):
        assert f"rater {name}: kernel ridge test MSE" in out
    assert out.count("same start") == 2  # budget 10: both strategies share the random start
    curves = json.loads((tmp_path / "curves.json").read_text())
    assert set(curves) == {"simulated", "nonlinear"}
    for r in curves.values():
        assert r["budgets"] == [10, 20, 30]
        A, R = np.array(r["active"]), np.array(r["random"])
        assert A.shape == R.shape == (2, 3)  # 2 seeds x 3 budgets
        np.testing.assert_array_equal(A[:, 0], R[:, 0])
        assert not np.allclose(A[:, 1:], R[:, 1:])  # the strategies do choose differently
        assert np.all(R[:, -1] < R[:, 0])  # more labels, lower test error
        assert 0.05 < np.mean(r["floor"]) < 0.13  # noise std 0.3 (0.09), 150 draws, clipped
    assert (tmp_path / "learning_curves.png").stat().st_size > 1000
