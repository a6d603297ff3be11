"""Style transfers: the active model restyles a take; the result is a new take, re-readable."""

from __future__ import annotations

import pytest
import sqlalchemy as sa

from app.errors import Conflict, NotFound
from app.motion import bvh
from app.services import transfers
from app.tables import Job, Take, Transfer
from tests.factories import TakeFactory, UserFactory
from tests.ml_data import assert_succeeded, count, prepare_small, run_jobs, seed_small


@pytest.fixture
def prepared(session, session_factory, test_settings):
    prepare_small(session, session_factory, test_settings)
    session.rollback()
    return session


def _demo_take(session) -> Take:
    return session.scalar(sa.select(Take).where(Take.source == "demo").order_by(Take.id))


@pytest.fixture
def admin_user(session):
    return UserFactory(role="admin")


def test_transfer_to_a_target(prepared, session_factory, test_settings, admin_user):
    take = _demo_take(prepared)
    row, job = transfers.create_transfer(
        prepared, take_id=take.id, target={"flow": 2.0, "weight": -1.0, "time": 1.5},
        user=admin_user,
    )
    assert row.created_by_id == job.created_by_id == admin_user.id
    assert (row.status, job.kind, job.payload["transfer_id"]) == ("queued", "transfers.run", row.id)
    assert_succeeded(run_jobs(session_factory, test_settings, prepared))
    out = transfers.get_transfer(prepared, row.id, user=admin_user)
    assert out["status"] == "succeeded" and out["result_take_id"] is not None
    report = out["report"]
    assert report["snippets"] and report["output_frames"] > 0
    for s in report["snippets"]:
        assert {"input_start", "input_end", "fragment", "pair", "alpha", "predicted", "target",
                "distance", "content_ssd"} <= set(s)
        assert s["target"] == {"flow": 2.0, "weight": -1.0, "time": 1.5}
    covered = sorted((s["input_start"], s["input_end"]) for s in report["snippets"])
    assert covered[0][0] == 0 and covered[-1][1] == take.n_frames
    result = prepared.get(Take, out["result_take_id"])
    assert result.source == "transfer"
    filename, data = transfers.transfer_bvh(prepared, row.id, user=admin_user)
    motion = bvh.parse(data.decode())
    assert motion.n_frames == report["output_frames"] == result.n_frames
    assert motion.skeleton.signature() == bvh.parse(take.original_bvh.decode()).skeleton.signature()


def test_transfer_with_keyframes_and_idempotency(prepared, session_factory, test_settings,
                                                 admin_user):
    take = _demo_take(prepared)
    keyframes = [{"time_s": 0.0, "flow": -2.0, "weight": 0.0, "time": 0.0},
                 {"time_s": 5.0, "flow": 2.0, "weight": 0.0, "time": 0.0}]
    owner, stranger = UserFactory(role="client"), UserFactory(role="client")
    a, job_a = transfers.create_transfer(prepared, take_id=take.id, keyframes=keyframes,
                                         user=owner, idempotency_key="x")
    b, job_b = transfers.create_transfer(prepared, take_id=take.id, keyframes=keyframes,
                                         user=owner, idempotency_key="x")
    assert (a.id, job_a.id) == (b.id, job_b.id)
    assert count(prepared, Transfer) == 1
    assert_succeeded(run_jobs(session_factory, test_settings, prepared))
    report = transfers.get_transfer(prepared, a.id, user=owner)["report"]
    flows = [s["target"]["flow"] for s in report["snippets"]]
    assert flows == sorted(flows) and flows[0] < flows[-1]  # the target rises over time
    # clients see only their own transfers
    assert transfers.list_transfers(prepared, user=owner)["total"] == 1
    assert transfers.list_transfers(prepared, user=stranger)["total"] == 0
    assert transfers.list_transfers(prepared, user=admin_user)["total"] == 1
    with pytest.raises(NotFound, match=f"transfer {a.id} not found"):
        transfers.get_transfer(prepared, a.id, user=stranger)
    with pytest.raises(NotFound, match=f"transfer {a.id} not found"):
        transfers.transfer_bvh(prepared, a.id, user=stranger)
    assert transfers.get_transfer(prepared, a.id, user=admin_user)["id"] == a.id


def test_no_model_yet_is_a_clear_conflict(session, admin_user):
    seed_small(session, n_performers=1)
    take = _demo_take(session)
    with pytest.raises(Conflict, match="no style model has been trained yet"):
        transfers.create_transfer(session, take_id=take.id, user=admin_user,
                                  target={"flow": 0.0, "weight": 0.0, "time": 0.0})
    assert count(session, Transfer) == 0 and count(session, Job) == 0


def test_bad_requests_write_nothing(prepared, admin_user):
    with pytest.raises(NotFound):
        transfers.create_transfer(prepared, take_id=10**6, user=admin_user,
                                  target={"flow": 0.0, "weight": 0.0, "time": 0.0})
    other = TakeFactory()  # another skeleton
    with pytest.raises(Conflict, match="skeleton"):
        transfers.create_transfer(prepared, take_id=other.id, user=admin_user,
                                  target={"flow": 0.0, "weight": 0.0, "time": 0.0})
    assert count(prepared, Transfer) == 0


def test_bvh_before_the_result_is_a_conflict(prepared, admin_user):
    take = _demo_take(prepared)
    row, _ = transfers.create_transfer(prepared, take_id=take.id, user=admin_user,
                                       target={"flow": 0.0, "weight": 0.0, "time": 0.0})
    with pytest.raises(Conflict, match="no result yet"):
        transfers.transfer_bvh(prepared, row.id, user=admin_user)


def test_other_frame_rate_is_a_conflict(prepared, admin_user):
    from app.demo.figure import PerformerStyle, perform_phrase
    from app.services.takes import add_take_from_motion

    motion = perform_phrase(PerformerStyle(), fps=15.0).motion
    take = add_take_from_motion(prepared, motion, name="15 fps", source="upload")
    prepared.commit()
    with pytest.raises(Conflict, match="15 fps"):
        transfers.create_transfer(prepared, take_id=take.id, user=admin_user,
                                  target={"flow": 0.0, "weight": 0.0, "time": 0.0})
