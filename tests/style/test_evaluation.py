import json

import numpy as np
import pytest

from app.motion.errors import ShapeError
from app.style.evaluation import (
    evaluate_protocol,
    random_splits,
    report_to_json,
    report_to_markdown,
    run_split,
)
from app.style.model_design import TrainingDataError


def test_random_splits_are_disjoint_deterministic_and_sized():
    a = random_splits(105, 7, 20, seed=3)
    b = random_splits(105, 7, 20, seed=3)
    for (tr, te), (tr2, te2) in zip(a, b, strict=True):
        np.testing.assert_array_equal(tr, tr2)
        np.testing.assert_array_equal(te, te2)
        assert len(te) == 20 and len(tr) == 85
        assert set(tr).isdisjoint(te) and len(set(tr) | set(te)) == 105
    assert not np.array_equal(random_splits(105, 1, 20, seed=4)[0][1], a[0][1])
    assert len(random_splits(100, 1, 0.25)[0][1]) == 25
    with pytest.raises(ShapeError, match="leaves no room"):
        random_splits(10, 1, 9)


@pytest.mark.parametrize("kind", ["ridge", "krr", "svr"])
def test_tuning_never_sees_test_rows(blends, kind):
    """Poisoning the test rows (inputs and labels) changes nothing the fit chose."""
    *_, Z, Y = blends
    train, test = random_splits(len(Z), 1, 20, seed=1)[0]
    clean = run_split(Z, Y, train, test, [kind])[kind]
    Zp, Yp = Z.copy(), Y.copy()
    rng = np.random.default_rng(0)
    Zp[test] = rng.normal(0, 50, size=Zp[test].shape)
    Yp[test] = rng.uniform(-3, 3, size=Yp[test].shape)
    poisoned = run_split(Zp, Yp, train, test, [kind])[kind]
    assert poisoned["hyperparameters"] == clean["hyperparameters"]
    assert poisoned["mse"] != clean["mse"]  # the poison did reach the scoring


def test_protocol_report_is_deterministic_and_complete(blends):
    *_, Z, Y = blends
    kw = dict(methods=("linear", "ridge", "krr"), n_splits=6, test_size=20, seed=5)
    r1 = evaluate_protocol(Z, Y, **kw)
    r2 = evaluate_protocol(Z, Y, **kw)
    assert r1["per_split"] == r2["per_split"]
    for kind in kw["methods"]:
        for f in ("flow", "weight", "time"):
            cell = r1["methods"][kind][f]
            assert cell["mse_mean"] >= 0 and cell["mse_std"] >= 0
            per = np.array(r1["per_split"][kind])[:, ("flow", "weight", "time").index(f)]
            assert cell["mse_mean"] == pytest.approx(per.mean())
    data = json.loads(report_to_json(r1))
    assert data["settings"]["n_splits"] == 6 and "per_split" not in data
    assert data["methods"]["krr"]["weight"]["mse_std"] == r1["methods"]["krr"]["weight"]["mse_std"]
    md = report_to_markdown(r1)
    assert "| Flow MSE |" in md and "Kernel Ridge Regression" in md and " ± " in md
    assert r1["methods"]["krr"]["hyperparameters"]["gamma"]["flow"]


@pytest.mark.slow
def test_parallel_equals_serial(blends):
    *_, Z, Y = blends
    kw = dict(methods=("linear", "krr"), n_splits=4, seed=2)
    serial = evaluate_protocol(Z, Y, n_jobs=1, **kw)
    parallel = evaluate_protocol(Z, Y, n_jobs=2, **kw)
    assert serial["per_split"] == parallel["per_split"]


def test_protocol_errors(blends):
    *_, Z, Y = blends
    with pytest.raises(TrainingDataError, match="fewer than the 10 CV folds"):
        evaluate_protocol(Z[:25], Y[:25], n_splits=1, test_size=20)
    with pytest.raises(ValueError, match="unknown methods"):
        evaluate_protocol(Z, Y, methods=("gp",), n_splits=1)
    with pytest.raises(ShapeError, match="E \\(n, 3\\)"):
        evaluate_protocol(Z, Y[:, :2], n_splits=1)


def test_kernel_models_beat_the_baseline_on_a_nonlinear_target():
    from .conftest import synthetic_blends

    *_, Z, Y = synthetic_blends(n_blends=160, noise=0.05, seed=7)
    rep = evaluate_protocol(Z, Y, methods=("linear", "krr"), n_splits=5, test_size=30)
    assert rep["methods"]["krr"]["mean"]["mse_mean"] < rep["methods"]["linear"]["mean"]["mse_mean"]
