"""Training: data assembly from labels, artefact row, activation policy, idempotency, curve."""

from __future__ import annotations

import numpy as np
import pytest
import sqlalchemy as sa

from app.errors import Conflict, InvalidInput, NotFound
from app.schemas.tasks import TrainPayload
from app.services import trained_models as models_service
from app.services import training
from app.services.job_types import ClaimedJob
from app.services.jobs import enqueue_job
from app.style.artifacts import load_artifact
from app.tables import Blend, Fragment, Job, Label, TrainedModel
from tests.factories import FragmentFactory, LabelFactory, UserFactory
from tests.ml_data import assert_succeeded, count, prepare_small, run_jobs, seed_small
from worker.context import JobContext


@pytest.fixture
def prepared(session, session_factory, test_settings):
    prepare_small(session, session_factory, test_settings)
    session.rollback()
    session.expire_all()
    return session


def _models(session) -> list[TrainedModel]:
    session.rollback()
    session.expire_all()
    return list(session.scalars(sa.select(TrainedModel).order_by(TrainedModel.id)))


def test_first_model_is_trained_and_activated(prepared):
    (model,) = _models(prepared)
    assert model.kind == "krr" and model.version == 1 and model.active
    assert model.decision["activated"] and model.decision["reason"] == "no model was active"
    assert model.decision["label_sources"] == {"estimate": model.decision["label_sources"]
                                               ["estimate"]}
    assert set(model.cv_scores) == {"flow", "weight", "time", "mean"}
    assert model.cv_scores["mean"] == pytest.approx(
        np.mean([model.cv_scores[f] for f in ("flow", "weight", "time")])
    )
    n_blends = count(prepared, Blend)
    assert model.decision["n_rows"] == n_blends
    artifact = load_artifact(model.artifact)
    assert artifact.kind == "krr" and len(artifact.label_ids) == n_blends
    assert artifact.settings["skeleton_id"] == model.hyperparameters["skeleton_id"]
    labels = set(prepared.scalars(sa.select(Label.id)))
    assert set(model.training_label_ids) <= labels and model.n_labels == len(labels)


def test_expert_labels_take_precedence_over_estimates(prepared):
    blend = prepared.scalar(sa.select(Blend).order_by(Blend.id))
    expert = UserFactory(role="expert")
    other = UserFactory(role="expert")
    LabelFactory(annotator=expert, blend=blend, flow=2.0, weight=-1.0, time=0.5)
    LabelFactory(annotator=other, blend=blend, flow=1.0, weight=-2.0, time=0.5)
    efforts = training.item_efforts(prepared)
    value, source, ids = efforts[f"b:{blend.id}"]
    assert source == "expert" and len(ids) == 2
    np.testing.assert_allclose(value, [1.5, -1.5, 0.5])
    data = training.training_set(prepared)
    row = data.blend_ids.index(blend.id)
    np.testing.assert_allclose(data.E[row], [1.5, -1.5, 0.5])
    assert data.sources["expert"] == 1


def test_activation_policy_compares_on_the_same_labels(prepared, session_factory, test_settings):
    first = _models(prepared)[0]
    # a deliberately worse recipe (ridge with a huge penalty: about the training mean)
    training.enqueue_training(prepared, kind="ridge", model_params={"alphas": [1e6]})
    assert_succeeded(run_jobs(session_factory, test_settings))
    first, worse = _models(prepared)
    assert first.active and not worse.active
    assert worse.decision["activated"] is False
    assert "worse than active model" in worse.decision["reason"]
    assert "on the same 30 labelled blends and 10 folds" in worse.decision["reason"]
    cmp = worse.decision["comparison"]
    assert cmp["models"] == {"new": worse.id, "active": first.id}
    assert cmp["n_rows"] == worse.decision["n_rows"] == 30 and cmp["cv"] == 10
    assert cmp["scores"]["new"]["mean"] > cmp["scores"]["active"]["mean"]
    assert np.array(cmp["scores"]["active"]["per_fold"]).shape == (10, 3)
    assert worse.decision["previous_model_id"] == first.id
    print(f"gate: {worse.decision['reason']}")

    # the worse model made active, with a stored CV error that looks unbeatable: the old
    # rule (stored CV means, from different label sets) would keep it; on the same labels
    # a better model wins
    models_service.activate_model(prepared, worse.id)
    prepared.execute(
        sa.update(TrainedModel).where(TrainedModel.id == worse.id)
        .values(cv_scores=dict(worse.cv_scores, mean=0.0))
    )
    prepared.commit()
    training.enqueue_training(prepared, kind="krr")
    assert_succeeded(run_jobs(session_factory, test_settings))
    better = _models(prepared)[2]
    assert better.active and better.decision["activated"] is True
    assert f"not worse than model {worse.id}'s" in better.decision["reason"]
    scores = better.decision["comparison"]["scores"]
    assert scores["new"]["mean"] < scores["active"]["mean"]
    # the same recipe on the same folds as the first model's comparison: the same errors
    np.testing.assert_allclose(scores["new"]["per_fold"], cmp["scores"]["active"]["per_fold"])

    print(f"gate: {better.decision['reason']}")

    # without the policy every new model is activated, with no comparison
    always = test_settings.model_copy(update={"activate_only_if_not_worse": False})
    training.enqueue_training(prepared, kind="linear")
    assert_succeeded(run_jobs(session_factory, always))
    models = _models(prepared)
    assert [m.active for m in models] == [False, False, False, True]
    assert models[3].decision["policy"] == "always" and models[3].version == 1
    assert "comparison" not in models[3].decision

    models_service.activate_model(prepared, first.id)
    assert [m.active for m in _models(prepared)] == [True, False, False, False]


def test_rerun_of_a_job_rewrites_its_model_row(prepared, session_factory, test_settings):
    job = enqueue_job(prepared, "models.train", {"kind": "ridge"})
    job.status, job.worker_id, job.attempts = "running", "test", 1  # as if claimed
    prepared.commit()
    for _ in range(2):
        with session_factory() as s:
            claimed = ClaimedJob(id=job.id, kind=job.kind, payload={"kind": "ridge"},
                                 attempts=1, max_attempts=3, priority=0, parent_id=None,
                                 created_by_id=None, worker_id="test")
            ctx = JobContext(session=s, settings=test_settings, job=claimed,
                             session_factory=session_factory)
            training.train_model(ctx, TrainPayload(kind="ridge"))
            s.commit()
    assert [m.kind for m in _models(prepared)] == ["krr", "ridge"]


def test_curve_of_a_pair(prepared):
    model = _models(prepared)[0]
    a, b = prepared.scalars(
        sa.select(Fragment.id).where(Fragment.action == "wave").order_by(Fragment.id).limit(2)
    ).all()
    curve = models_service.model_curve(prepared, model.id, a, b, points=7)
    assert curve["alpha"] == pytest.approx(np.linspace(-0.25, 1.25, 7).tolist())
    for f in ("flow", "weight", "time"):
        assert len(curve[f]) == 7 and np.all(np.isfinite(curve[f]))
    # the model learnt the endpoints: near alpha = 0 the blend is fragment a itself
    efforts = training.item_efforts(prepared)
    e_a = efforts[f"f:{a}"][0]
    at0 = np.array([curve[f][1] for f in ("flow", "weight", "time")])  # alpha = 0
    assert np.abs(at0 - e_a).max() < 1.0
    with pytest.raises(NotFound):
        models_service.model_curve(prepared, 10**6, a, b)
    with pytest.raises(InvalidInput):
        models_service.model_curve(prepared, model.id, a, b, points=1)
    other = FragmentFactory()
    with pytest.raises(Conflict, match="different skeletons"):
        models_service.model_curve(prepared, model.id, a, other.id)


def test_not_enough_labels(session):
    seed_small(session, n_performers=2)
    with pytest.raises(Conflict, match="blends are labelled"):
        training.enqueue_training(session)
    with pytest.raises(InvalidInput):
        training.enqueue_training(session, kind="forest", check_data=False)
    assert count(session, Job) == 0
    with pytest.raises(Conflict, match="no labelled blends"):
        training.training_set(session)
