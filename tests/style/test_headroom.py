"""Noise floor, linear share, headroom share and the paired test of the Table 1 report."""

import numpy as np
import pytest

from app.motion.errors import ShapeError
from app.style.evaluation import evaluate_protocol, report_to_markdown
from app.style.headroom import headroom_analysis, linear_share, noise_floor, repeat_pairs


def test_repeat_pairs_and_noise_floor():
    items = ["a", "b", "a", "a", "b"]
    who = ["x", "x", "y", "x", "y"]
    E = np.arange(15, dtype=float).reshape(5, 3)
    first, second = repeat_pairs(items, who, E)
    np.testing.assert_array_equal(first, [E[0]])  # only x rated a twice
    np.testing.assert_array_equal(second, [E[3]])
    assert noise_floor(first, second, [1, 1]) is None  # too few pairs: unknown
    rng = np.random.default_rng(0)
    t = rng.normal(size=(4000, 3))
    a = t + 0.3 * rng.normal(size=t.shape)
    b = t + 0.3 * rng.normal(size=t.shape)
    np.testing.assert_allclose(noise_floor(a, b, [1] * 10), 0.09, rtol=0.06)
    np.testing.assert_allclose(noise_floor(a, b, [2] * 10), 0.045, rtol=0.06)
    with pytest.raises(ShapeError):
        repeat_pairs(["a"], [], [[0, 0, 0]])


def test_linear_share():
    E = np.array([[1.0, 0, 2], [-1, 0, -2], [0, 0, 0]])
    np.testing.assert_allclose(linear_share(E, E), [1, np.nan, 1])
    np.testing.assert_allclose(linear_share(E, np.zeros_like(E))[[0, 2]], [0, 0])


def test_headroom_share_and_verdicts():
    rng = np.random.default_rng(1)
    lin = 0.2 + 0.01 * rng.normal(size=(40, 3))
    better = lin - np.array([0.05, 0.0, -0.05]) + 0.01 * rng.normal(size=(40, 3))
    out = headroom_analysis({"linear": lin, "krr": better}, [0.1, 0.1, 0.1], [0.9, 0.8, 0.7])
    flow, weight, time = (out[f]["methods"]["krr"] for f in ("flow", "weight", "time"))
    assert flow["headroom_share"] == pytest.approx(0.5, abs=0.05)
    assert flow["significant"] and flow["p_value"] < 1e-6
    assert flow["verdict"] == "better than linear"
    assert not weight["significant"] and weight["verdict"] == "not significant"
    assert time["verdict"] == "worse than linear" and not time["significant"]
    assert out["flow"]["linear_share"] == 0.9 and out["flow"]["noise_floor"] == 0.1
    unknown = headroom_analysis({"linear": lin, "krr": better}, None, [0.9] * 3)
    assert unknown["flow"]["noise_floor"] == "unknown"
    assert unknown["flow"]["methods"]["krr"]["headroom_share"] is None


def _blends(n, nonlinear, seed=0):
    rng = np.random.default_rng(seed)
    Z = rng.normal(size=(n, 13))
    Z[:, -1] = rng.uniform(0, 1, n)
    a = Z[:, 12:13]
    E = (1 - a) * Z[:, 6:9] + a * Z[:, 9:12] + 0.2 * rng.normal(size=(n, 3))
    if nonlinear:
        E += 1.2 * np.sin(1.5 * Z[:, :3]) * a * (1 - a) * 4
    return Z, E


def test_report_tells_a_real_gain_from_none():
    floor = [0.04] * 3  # the added noise's variance
    Z, E = _blends(80, nonlinear=True)
    rep = evaluate_protocol(Z, E, methods=("linear", "krr"), n_splits=12, test_size=16,
                            cv=5, noise_floor=floor, noise_floor_source="the generator")
    found = [rep["headroom"]["factors"][f]["methods"]["krr"] for f in ("flow", "weight", "time")]
    assert sum(k["significant"] and k["headroom_share"] > 0.3 for k in found) >= 2, found
    md = report_to_markdown(rep)
    assert "| Flow | 0.040 |" in md and "noise floor from the generator" in md

    Z, E = _blends(80, nonlinear=False)
    rep = evaluate_protocol(Z, E, methods=("linear", "krr"), n_splits=12, test_size=16, cv=5)
    assert rep["headroom"]["noise_floor_source"] == "unknown"
    for f in ("flow", "weight", "time"):
        row = rep["headroom"]["factors"][f]
        assert row["noise_floor"] == "unknown" and row["linear_share"] > 0.8
        assert row["methods"]["krr"]["verdict"] != "better than linear"
    assert "not significant" in report_to_markdown(rep)
