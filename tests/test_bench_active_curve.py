"""The active-vs-random learning-curve benches: the helpers, a --quick run of the core bench,
and the service bench's loop (labels stored, models trained and scores stored through the
service) and its --quick run on Bandai."""

from __future__ import annotations

import json
from collections import Counter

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


# --- the same comparison through the service's own functions ----------------------------


@pytest.fixture(scope="module")
def service_db(tmp_path_factory):
    """The service bench's template database (takes, fragments, matching, experts) and a
    pool of 30 generated blends, each seed fragment rated by the three experts."""
    from tests.conftest import SHARED_DATA

    data = SHARED_DATA / "data"
    if not data.is_dir():
        pytest.skip(f"the Bandai Namco corpus is not at {data}")
    from bench import bench_active_service as svc

    tmp = tmp_path_factory.mktemp("active_service")
    template, experts = svc.build_template(data, tmp / "template.db")
    base = template.copy(tmp / "base.db")
    blend_ids = svc.generate_pool(base, 30, seed=3)
    import sqlalchemy as sa

    from app.tables import Fragment

    with base.factory() as session:
        frag_ids = list(session.scalars(sa.select(Fragment.id).order_by(Fragment.id)))
    desc = svc.describe_items(base, frag_ids, blend_ids, [])["simulated"]
    raters = svc.experts_of("simulated", 3, 0.3, 0.0)
    svc.rate_fragments(base, experts, raters, desc["fragment"])
    yield svc, base, experts, raters, desc, blend_ids
    base.close()
    template.close()


def _loop(service_db, strategy: str, tmp_path):
    svc, base, experts, raters, desc, blend_ids = service_db
    from app.tables import Blend

    db = base.copy(tmp_path / f"{strategy}.db")
    with db.factory() as session:  # two test rows on the pair of a pool blend
        some = session.get(Blend, blend_ids[0])
        pair = [some.fragment_i_id, some.fragment_j_id]
    test = (np.array([pair, pair]), np.array([0.3, 0.8]), np.zeros((2, 3)))
    curve = svc.labelling_loop(db, experts, raters, desc["blend"], strategy=strategy,
                               budgets=[6, 9, 12], step=3, test=test)
    return db, curve


@pytest.mark.realdata
@pytest.mark.slow
@pytest.mark.parametrize("strategy", ["active", "random"])
def test_the_service_loop_labels_trains_and_scores_through_the_service(
    service_db, strategy, tmp_path
):
    import sqlalchemy as sa

    from app.tables import Label, TrainedModel
    from app.tables.labels import LabelQueueItem

    svc, _, experts, _, _, blend_ids = service_db
    db, curve = _loop(service_db, strategy, tmp_path)
    assert curve["n_labels"] == [6, 9, 12] and curve["models"] == 3
    assert len(curve["mse_per_factor"]) == 3 and all(len(m) == 3 for m in curve["mse_per_factor"])
    with db.factory() as session:
        labels = session.execute(
            sa.select(Label.annotator_id, Label.blend_id)
            .where(Label.source == "expert", Label.blend_id.is_not(None))
        ).all()
        # 12 labels: 12 distinct pool blends, the three experts in turn
        assert len(labels) == len({b for _, b in labels}) == 12
        assert {b for _, b in labels} <= set(blend_ids)
        assert sorted(Counter(a for a, _ in labels).values()) == [4, 4, 4]
        assert set(Counter(a for a, _ in labels)) == set(experts)
        # no machine estimate of a blend: the models learnt from these labels only
        assert session.scalar(sa.select(sa.func.count()).select_from(Label).where(
            Label.source == "estimate", Label.blend_id.is_not(None))) == 0
        models = session.scalars(sa.select(TrainedModel).order_by(TrainedModel.id)).all()
        assert [m.decision["n_rows"] for m in models] == [6, 9, 12]
        assert all(m.decision["activated"] for m in models) and models[-1].active
        scores = dict(session.execute(sa.select(LabelQueueItem.item_key, LabelQueueItem.score)
                                      .where(LabelQueueItem.item_key.like("b:%"))).all())
    # each training stored the active model's scores; the random arm then zeroes them
    assert all(n > 20 for n in curve["scored"])
    if strategy == "active":
        rated = {b for _, b in labels}
        assert min(scores[f"b:{b}"] for b in blend_ids if b not in rated) > 0  # unflagged
    else:
        assert set(scores.values()) == {0.0}
    db.close()


@pytest.mark.realdata
@pytest.mark.slow
def test_service_bench_quick_run_reports_both_raters(bandai_dir, tmp_path, capsys):
    from bench import bench_active_service

    assert bench_active_service.main(
        ["--quick", "--data", str(bandai_dir), "--out", str(tmp_path)]
    ) == 0
    out = capsys.readouterr().out
    for name in ("simulated", "nonlinear"):
        assert f"rater {name} through the service" in out
    curves = json.loads((tmp_path / "curves.json").read_text())
    assert set(curves) == {"simulated", "nonlinear"}
    for r in curves.values():
        assert r["budgets"] == [6, 11, 16]
        A, R = np.array(r["active"]), np.array(r["random"])
        assert A.shape == R.shape == (1, 3)
        np.testing.assert_array_equal(A[:, 0], R[:, 0])  # no model yet: the same first labels
        assert r["models_trained"] == [3, 3]
        assert 0.02 < np.mean(r["floor"]) < 0.2
    assert (tmp_path / "learning_curves.png").stat().st_size > 1000
