"""Blend planning by the active model's posterior variance (strategy "active")."""

from __future__ import annotations

import pytest
import sqlalchemy as sa

from app.errors import Conflict
from app.services import blends as blends_service
from app.services.active import plan_active_blends
from app.services.blends import candidate_pairs
from app.tables import Blend, Job
from tests.ml_data import assert_succeeded, prepare_small, run_jobs


@pytest.fixture
def prepared(session, session_factory, test_settings):
    prepare_small(session, session_factory, test_settings)
    session.rollback()
    session.expire_all()
    return session


def test_active_is_the_default_once_a_model_is_active(prepared, session_factory, test_settings):
    before = set(prepared.scalars(sa.select(Blend.id)))
    job = blends_service.enqueue_blend_generation(prepared, count=4)
    assert job.payload["strategy"] == "active"
    random_job = blends_service.enqueue_blend_generation(prepared, count=2, strategy="random",
                                                         seed=9)
    assert random_job.payload["strategy"] == "random"
    assert_succeeded(run_jobs(session_factory, test_settings, prepared))
    new = prepared.scalars(sa.select(Blend).where(Blend.id.not_in(before))).all()
    assert len(new) == 6
    pairs = candidate_pairs(prepared)
    plan, model_id = plan_active_blends(
        prepared, pairs, 4, -0.25, 1.25, lengths=blends_service.pair_lengths(prepared, pairs)
    )
    plan = plan.items()
    assert len(plan) == 4 and model_id is not None
    # the planned blends are the ones the first job made (the plan is deterministic)
    made = {(b.fragment_i_id, b.fragment_j_id, round(b.alpha, 3)) for b in new}
    assert set(plan) <= made


def test_active_needs_a_model(prepared):
    prepared.execute(sa.text("UPDATE trained_models SET active = false"))
    prepared.commit()
    assert blends_service.enqueue_blend_generation(prepared, count=2).payload["strategy"] == \
        "random"
    with pytest.raises(Conflict, match="needs an active model"):
        blends_service.enqueue_blend_generation(prepared, count=2, strategy="active")
    assert prepared.scalar(sa.select(sa.func.count()).select_from(Job).where(
        Job.kind == "blends.generate", Job.payload["strategy"].as_string() == "active")) == 0
