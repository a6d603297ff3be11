"""Live preview: the job's pipeline for one target, segmentation kept per (take, model)."""

from __future__ import annotations

import pytest
import sqlalchemy as sa

from app.errors import InvalidInput, NotFound
from app.motion import bvh
from app.services import previews, transfers
from app.tables import Job, Take, TrainedModel, Transfer
from tests.factories import UserFactory
from tests.ml_data import assert_succeeded, count, prepare_small, run_jobs

TARGET = {"flow": 2.0, "weight": -1.0, "time": 1.5}


@pytest.fixture
def prepared(session, session_factory, test_settings):
    prepare_small(session, session_factory, test_settings)
    session.rollback()
    previews.preview_cache().clear()
    yield session
    previews.preview_cache().clear()


def _demo_take(session) -> Take:
    return session.scalar(sa.select(Take).where(Take.source == "demo").order_by(Take.id))


@pytest.fixture
def admin_user(session):
    return UserFactory(role="admin")


def test_preview_is_the_queued_transfer_without_a_job(prepared, session_factory, test_settings,
                                                      admin_user):
    jobs = count(prepared, Job)
    take = _demo_take(prepared)
    first = previews.preview_transfer(prepared, take_id=take.id, target=TARGET, user=admin_user)
    assert first["segmentation_cached"] is False
    assert count(prepared, Transfer) == 0 and count(prepared, Job) == jobs  # nothing stored
    again = previews.preview_transfer(prepared, take_id=take.id, target=TARGET, user=admin_user)
    assert again["segmentation_cached"] is True
    assert again["motion"] == first["motion"]

    row, _ = transfers.create_transfer(prepared, take_id=take.id, target=TARGET, user=admin_user)
    assert_succeeded(run_jobs(session_factory, test_settings, prepared))
    job = transfers.get_transfer(prepared, row.id, user=admin_user)["report"]
    keys = ("input_start", "input_end", "fragment", "pair", "alpha", "predicted")
    assert [tuple(s[k] for k in keys) for s in first["report"]["snippets"]] == [
        tuple(s[k] for k in keys) for s in job["snippets"]]
    motion = first["motion"]
    stored = bvh.parse(transfers.transfer_bvh(prepared, row.id, user=admin_user)[1].decode())
    assert motion["n_frames"] == stored.n_frames == job["output_frames"]
    assert len(motion["positions"]) == motion["n_frames"] * motion["n_joints"] * 3


def test_new_targets_reuse_the_segmentation_and_a_model_change_drops_it(prepared, admin_user):
    take = _demo_take(prepared)
    other = {"flow": -2.0, "weight": 1.0, "time": -1.0}
    a = previews.preview_transfer(prepared, take_id=take.id, target=TARGET, user=admin_user)
    b = previews.preview_transfer(prepared, take_id=take.id, target=other, user=admin_user)
    assert (a["segmentation_cached"], b["segmentation_cached"]) == (False, True)
    assert b["target"] == other and b["report"]["snippets"][0]["target"] == other
    assert b["motion"] != a["motion"]
    model = prepared.scalar(sa.select(TrainedModel).where(TrainedModel.active.is_(True)))
    assert previews.preview_cache().keys() == [(take.id, model.id, model.version)]
    model.version = (model.version or 1) + 1  # retrained in place: another database version
    prepared.flush()
    c = previews.preview_transfer(prepared, take_id=take.id, target=other, user=admin_user)
    assert c["segmentation_cached"] is False
    assert previews.preview_cache().keys() == [(take.id, model.id, model.version)]


def test_the_cache_is_bounded_lru():
    cache = previews.SegmentationCache(maxsize=2)
    for take_id in (1, 2, 1, 3):
        if cache.get((take_id, 7, 1)) is None:
            cache.put((take_id, 7, 1), object())
    assert cache.keys() == [(1, 7, 1), (3, 7, 1)]
    cache.put((1, 8, 1), object())  # another model: the earlier model's entries go
    assert cache.keys() == [(1, 8, 1)]
    with pytest.raises(ValueError):
        previews.SegmentationCache(maxsize=0)


def test_long_takes_and_other_clients_takes_are_refused(prepared, admin_user):
    take = _demo_take(prepared)
    seconds = take.n_frames / take.fps
    with pytest.raises(InvalidInput, match="queued transfer"):
        previews.preview_transfer(prepared, take_id=take.id, target=TARGET, user=admin_user,
                                  max_seconds=seconds - 0.5)
    owner, stranger = UserFactory(role="client"), UserFactory(role="client")
    take.created_by_id = owner.id
    prepared.flush()
    with pytest.raises(NotFound):
        previews.preview_transfer(prepared, take_id=take.id, target=TARGET, user=stranger)
    assert previews.preview_transfer(prepared, take_id=take.id, target=TARGET, user=owner)
    assert len(previews.preview_cache()) == 1
