"""Evaluations: the Table 1 protocol on stored labels, stored report/markdown/chart, chunks."""

from __future__ import annotations

import pytest
import sqlalchemy as sa

from app.errors import Conflict, NotFound
from app.services import evaluations
from app.services.training import training_set
from app.style.evaluation import evaluate_protocol
from app.tables import Blend, Evaluation, Job
from tests.factories import LabelFactory, UserFactory
from tests.ml_data import assert_succeeded, count, prepare_small, run_jobs

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
METHODS = ("linear", "ridge", "krr", "svr")


@pytest.fixture
def prepared(session, session_factory, test_settings):
    prepare_small(session, session_factory, test_settings)
    session.rollback()
    return session


def test_evaluation_stores_report_markdown_and_chart(prepared, session_factory, test_settings):
    row, job = evaluations.create_evaluation(prepared, splits=2, test_size=6, seed=1)
    assert (row.status, row.job_id, job.kind) == ("queued", job.id, "evaluations.run")
    assert_succeeded(run_jobs(session_factory, test_settings, prepared))
    out = evaluations.get_evaluation(prepared, row.id)
    assert out["status"] == "succeeded"
    report = out["report"]
    assert set(report["methods"]) == set(METHODS)
    for kind in METHODS:
        for f in ("flow", "weight", "time", "mean"):
            entry = report["methods"][kind][f]
            assert entry["mse_mean"] >= 0 and entry["mse_std"] >= 0
    assert report["settings"]["n_splits"] == 2 and report["settings"]["n_test"] == 6
    assert "Kernel Ridge Regression" in out["markdown"] and "Flow MSE" in out["markdown"]
    assert evaluations.evaluation_chart(prepared, row.id).startswith(PNG_MAGIC)
    listed = evaluations.list_evaluations(prepared)
    assert listed["total"] == 1 and listed["items"][0]["id"] == row.id


@pytest.mark.slow
def test_chunked_evaluation_equals_the_direct_protocol(
    prepared, session_factory, test_settings, monkeypatch
):
    monkeypatch.setattr(evaluations, "CHUNK_SPLITS", 2)
    row, job = evaluations.create_evaluation(prepared, splits=3, test_size=6, seed=4)
    jobs = run_jobs(session_factory, test_settings, prepared)
    assert_succeeded(jobs)
    assert len([j for j in jobs if j.parent_id == job.id]) == 2
    got = evaluations.get_evaluation(prepared, row.id)["report"]
    data = training_set(prepared)
    want = evaluate_protocol(
        data.Z, data.E, n_splits=3, test_size=6, seed=4, cv=10,
        model_params={k: ({} if k == "linear" else {"endpoints": True}) for k in METHODS},
    )
    for kind in METHODS:
        for f in ("flow", "weight", "time", "mean"):
            assert got["methods"][kind][f]["mse_mean"] == pytest.approx(
                want["methods"][kind][f]["mse_mean"], rel=1e-9
            )
    for f in ("flow", "weight", "time"):
        for kind in ("ridge", "krr", "svr"):
            assert got["headroom"]["factors"][f]["methods"][kind]["gain"] == pytest.approx(
                want["headroom"]["factors"][f]["methods"][kind]["gain"], rel=1e-9, abs=1e-12
            )


def test_report_has_headroom_with_the_floor_from_hidden_repeats(
    prepared, session_factory, test_settings
):
    # no expert labels yet: the floor is unknown, and the report says so
    row, _ = evaluations.create_evaluation(prepared, splits=4, test_size=6, seed=1)
    assert_succeeded(run_jobs(session_factory, test_settings, prepared))
    out = evaluations.get_evaluation(prepared, row.id)
    head = out["report"]["headroom"]
    assert head["noise_floor_source"] == "unknown"
    for f in ("flow", "weight", "time"):
        entry = head["factors"][f]
        assert entry["noise_floor"] == "unknown" and 0 <= entry["linear_share"] <= 1
        assert set(entry["methods"]) == {"ridge", "krr", "svr"}
        for m in entry["methods"].values():
            assert m["headroom_share"] is None and m["verdict"] in (
                "better than linear", "worse than linear", "not significant")
            assert m["p_value"] is None or 0 <= m["p_value"] <= 1
    assert "| Flow | unknown |" in out["markdown"]

    # one expert rates every blend once and 8 of them again (hidden repeats), 0.5 apart
    expert = UserFactory(role="expert")
    blends = prepared.scalars(sa.select(Blend).order_by(Blend.id)).all()
    for k, b in enumerate(blends):
        LabelFactory(annotator=expert, blend=b, flow=0.1 * (k % 7), weight=0.0, time=0.0)
        if k < 8:
            LabelFactory(annotator=expert, blend=b, flow=0.1 * (k % 7) + 0.5, weight=0.0,
                         time=0.0, is_repeat=True)
    prepared.commit()
    row, _ = evaluations.create_evaluation(prepared, splits=4, test_size=6, seed=1)
    assert_succeeded(run_jobs(session_factory, test_settings, prepared))
    out = evaluations.get_evaluation(prepared, row.id)
    head = out["report"]["headroom"]
    assert head["noise_floor_source"] == "8 hidden test-retest repeats"
    # s2 = 0.5^2 / 2 on flow, 0 elsewhere; every row averages one expert label
    assert head["factors"]["flow"]["noise_floor"] == pytest.approx(0.125)
    assert head["factors"]["weight"]["noise_floor"] == 0.0
    assert "| Flow | 0.125 |" in out["markdown"]


def test_status_follows_a_failed_job(prepared):
    row, job = evaluations.create_evaluation(prepared, splits=1, test_size=5)
    prepared.execute(sa.update(Job).where(Job.id == job.id).values(status="failed"))
    prepared.commit()
    assert evaluations.get_evaluation(prepared, row.id)["status"] == "failed"
    with pytest.raises(Conflict, match="no chart yet"):
        evaluations.evaluation_chart(prepared, row.id)


def test_bad_requests_write_nothing(prepared):
    with pytest.raises(Conflict, match="test_size"):
        evaluations.create_evaluation(prepared, splits=3, test_size=10**4)
    with pytest.raises(NotFound):
        evaluations.get_evaluation(prepared, 10**6)
    assert count(prepared, Evaluation) == 0


def test_no_labels_is_a_conflict(session):
    with pytest.raises(Conflict):
        evaluations.create_evaluation(session, splits=3, test_size=5)
    assert count(session, Evaluation) == 0
