"""The labelling queue (app.services.label_queue): the triggers keep it, information orders
items within the coverage rules, the spread orders what is still tied; on both databases."""

from __future__ import annotations

import numpy as np
import pytest
import sqlalchemy as sa

from app.services import handout
from app.services import label_queue as queue
from app.services import labels as svc
from app.services.project import update_project_settings
from app.services.trained_models import activate_model, active_model, load_model_artifact
from app.services.training import enqueue_training
from app.style.active import information_order, information_scores
from app.style.features import build_z
from app.tables import Blend, Fragment, Label, LabelAssignment, Take, TrainedModel, User
from app.tables.labels import (
    LabelProgress,
    LabelQueueCluster,
    LabelQueueItem,
    item_key,
    parse_item_key,
)
from tests.factories import BlendFactory, FragmentFactory, TakeFactory, UserFactory
from tests.ml_data import assert_succeeded, prepare_small, run_jobs

V = {"flow": 0.5, "weight": -1.0, "time": 2.5}


def _queue(session) -> dict[str, tuple]:
    session.expire_all()
    rows = session.execute(sa.select(
        LabelQueueItem.item_key, LabelQueueItem.cluster, LabelQueueItem.labelable,
        LabelQueueItem.n, LabelQueueItem.spread_key,
    ))
    return {key: tuple(rest) for key, *rest in rows}


def _expected(session) -> dict[str, tuple]:
    """The queue computed from scratch: every item, its cluster, labelable, first ratings."""
    counts = dict(session.execute(
        sa.select(Label.item_key, sa.func.count())
        .where(Label.source == "expert", Label.is_repeat.is_(False))
        .group_by(Label.item_key)
    ).all())
    out = {}
    for f in session.scalars(sa.select(Fragment)):
        key = item_key("fragment", f.id)
        out[key] = (f.cluster, True, counts.get(key, 0), queue.spread_key("fragment", f.id))
    for b in session.scalars(sa.select(Blend)):
        key = item_key("blend", b.id)
        cluster = session.get(Fragment, b.fragment_i_id).cluster
        out[key] = (cluster, not b.flagged, counts.get(key, 0), queue.spread_key("blend", b.id))
    return out


def _totals(session) -> dict[int | None, int]:
    rows = session.execute(
        sa.select(LabelQueueCluster.cluster, sa.func.sum(LabelQueueCluster.items))
        .group_by(LabelQueueCluster.cluster)
    )
    return {(None if c == -1 else c): int(n) for c, n in rows if n}


def _expected_totals(session) -> dict[int | None, int]:
    out: dict[int | None, int] = {}
    for cluster, labelable, _, _ in _expected(session).values():
        if labelable:
            out[cluster] = out.get(cluster, 0) + 1
    return out


def _progress(session) -> dict[tuple[int, int | None], int]:
    rows = session.execute(sa.select(
        LabelProgress.annotator_id, LabelProgress.cluster, LabelProgress.n))
    return {(a, None if c == -1 else c): n for a, c, n in rows if n}


def _expected_progress(session) -> dict[tuple[int, int | None], int]:
    items = _expected(session)
    out: dict[tuple[int, int | None], int] = {}
    for label in session.scalars(sa.select(Label).where(
        Label.source == "expert", Label.is_repeat.is_(False)
    )):
        cluster, labelable, _, _ = items[label.item_key]
        if labelable:
            key = (label.annotator_id, cluster)
            out[key] = out.get(key, 0) + 1
    return out


def _check(session) -> None:
    assert _queue(session) == _expected(session)
    assert _totals(session) == _expected_totals(session)
    assert _progress(session) == _expected_progress(session)


def test_the_queue_follows_every_write_to_items_and_labels(session):
    """Inserts, flagging, cluster changes, labels, revisions, undo, and cascaded deletes."""
    a, b = UserFactory(), UserFactory()
    take = TakeFactory()
    f1, f2, f3 = (FragmentFactory(take=take, cluster=c) for c in (0, 1, None))
    blend = BlendFactory(fragment_i=f1, fragment_j=f2)
    flagged = BlendFactory(fragment_i=f2, fragment_j=f1, flagged=True)
    session.commit()
    _check(session)
    assert _totals(session) == {0: 2, 1: 1, None: 1}
    for user in (a, b):
        svc.submit_label(session, user, "blend", blend.id, V)
    svc.submit_label(session, a, "fragment", f3.id, V)
    svc.submit_label(session, a, "fragment", f3.id, {**V, "flow": 1.0})  # a revision
    svc.upsert_estimate(session, "fragment", f1.id, V)
    session.commit()
    _check(session)
    assert _queue(session)[item_key("blend", blend.id)][2] == 2
    assert _progress(session) == {(a.id, 0): 1, (b.id, 0): 1, (a.id, None): 1}
    own = session.scalar(sa.select(Label).where(Label.annotator_id == b.id))
    svc.delete_label(session, b, own.id)
    session.execute(sa.update(Blend).where(Blend.id == flagged.id).values(flagged=False))
    session.execute(sa.update(Blend).where(Blend.id == blend.id).values(flagged=True))
    session.execute(sa.update(Fragment).where(Fragment.id == f1.id).values(cluster=7))
    session.commit()
    _check(session)
    assert _totals(session) == {1: 2, 7: 1, None: 1}  # the unflagged blend is f2's
    session.delete(session.get(User, a.id))  # cascades to a's labels
    session.commit()
    _check(session)
    session.execute(sa.delete(Blend))
    session.execute(sa.delete(Take).where(Take.id == take.id))  # cascades to its fragments
    session.commit()
    assert _queue(session) == {} and _totals(session) == {} and _progress(session) == {}


def _score(session, scores: dict[str, float]) -> None:
    for key, value in scores.items():
        session.execute(
            sa.update(LabelQueueItem).where(LabelQueueItem.item_key == key).values(score=value)
        )
    session.commit()


def _served(session, user) -> str:
    nxt = handout.next_item(session, user)
    return item_key(nxt.item_type, nxt.item_id)


def test_information_orders_items_of_one_coverage_rank(session):
    user = UserFactory()
    frags = [FragmentFactory() for _ in range(6)]
    update_project_settings(session, {"labels_per_item": 1, "repeat_share": 0.0})
    keys = [item_key("fragment", f.id) for f in frags]
    _score(session, dict(zip(keys, [0.3, 2.5, 0.0, 1.1, 0.7, 0.0], strict=True)))
    order = []
    for _ in range(4):
        order.append(_served(session, user))
        kind, number = parse_item_key(order[-1])
        svc.submit_label(session, user, kind, number, V)
    assert order == [keys[1], keys[3], keys[4], keys[0]]  # highest variance first


def test_coverage_wins_over_information(session):
    u1, u2 = UserFactory(), UserFactory()
    low, high, mid = (FragmentFactory() for _ in range(3))
    keys = {f.id: item_key("fragment", f.id) for f in (low, high, mid)}
    _score(session, {keys[low.id]: 0.1, keys[high.id]: 5.0, keys[mid.id]: 1.0})
    # an item one rating short of labels_per_item goes first, however certain the model is
    update_project_settings(session, {"labels_per_item": 2, "repeat_share": 0.0})
    svc.submit_label(session, u1, "fragment", low.id, V)
    assert _served(session, u2) == keys[low.id]
    # with one rating wanted, an item another expert holds is not handed out again
    session.execute(sa.delete(LabelAssignment))
    session.execute(sa.delete(Label))
    session.commit()
    update_project_settings(session, {"labels_per_item": 1})
    assert _served(session, u1) == keys[high.id]
    assert _served(session, u2) == keys[mid.id]
    # a skipped item comes after every other, its variance notwithstanding
    handout.skip_item(session, u1, "fragment", high.id)
    assert _served(session, u1) == keys[low.id]  # mid is u2's
    handout.skip_item(session, u1, "fragment", low.id)
    assert _served(session, u1) == keys[mid.id]  # held by u2, but not skipped
    handout.skip_item(session, u1, "fragment", mid.id)
    assert _served(session, u1) == keys[high.id]  # the longest-skipped first


def test_ties_spread_experts_by_their_start_on_the_ring(session):
    users = [UserFactory() for _ in range(4)]
    frags = [FragmentFactory() for _ in range(12)]
    update_project_settings(session, {"labels_per_item": 1, "repeat_share": 0.0})
    ring = {item_key("fragment", f.id): queue.spread_key("fragment", f.id) for f in frags}
    free = set(ring)
    for user in users:
        start = queue.expert_start(user.id)
        expected = min(free, key=lambda k: (ring[k] - start) % queue.RING)
        got = _served(session, user)
        assert got == expected
        free.discard(got)  # held by this expert from now on


def test_no_active_model_means_no_scores(session):
    frags = [FragmentFactory() for _ in range(3)]
    _score(session, {item_key("fragment", f.id): 1.0 for f in frags})
    assert queue.refresh_scores(session) == {"model_id": None, "scored": 0}
    session.commit()
    assert set(session.scalars(sa.select(LabelQueueItem.score))) == {0.0}


@pytest.fixture
def with_model(session, session_factory, test_settings):
    prepare_small(session, session_factory, test_settings)
    return session


def _variances(session) -> dict[str, float]:
    """Each labelable blend's information score under the active kernel ridge model (the
    core's variance-reduction score over the scored blends), computed here from the
    artefact."""
    artifact = load_model_artifact(active_model(session))
    index = {int(f): k for k, f in enumerate(artifact.fragment_ids)}
    blends = session.scalars(
        sa.select(Blend).where(Blend.flagged.is_(False)).order_by(Blend.id)).all()
    known = [b for b in blends if b.fragment_i_id in index and b.fragment_j_id in index]
    Z = build_z(
        artifact.fragment_coefficients, artifact.fragment_efforts,
        np.array([[index[b.fragment_i_id], index[b.fragment_j_id]] for b in known]),
        np.array([b.alpha for b in known]),
    )
    v = information_scores(artifact.model, Z, greedy=queue.SCORE_GREEDY)
    return {item_key("blend", b.id): float(x) for b, x in zip(known, v, strict=True)}


def _greedy_batch(session) -> list[str]:
    """The blends of the core's greedy information order under the active model, in order."""
    scores = _variances(session)
    keys = sorted(scores)
    artifact = load_model_artifact(active_model(session))
    index = {int(f): k for k, f in enumerate(artifact.fragment_ids)}
    ids = sorted(int(k[2:]) for k in keys)
    blends = {b.id: b for b in session.scalars(sa.select(Blend).where(Blend.id.in_(ids)))}
    Z = build_z(
        artifact.fragment_coefficients, artifact.fragment_efforts,
        np.array([[index[blends[b].fragment_i_id], index[blends[b].fragment_j_id]] for b in ids]),
        np.array([blends[b].alpha for b in ids]),
    )
    picks = information_order(artifact.model, Z, 3)[0]
    return [item_key("blend", ids[p]) for p in picks]


def test_with_a_model_the_most_informative_item_comes_first(with_model):
    session = with_model
    user = UserFactory()
    update_project_settings(session, {"labels_per_item": 1, "repeat_share": 0.0})
    result = queue.refresh_scores(session)
    session.commit()
    expected = _variances(session)
    assert result["scored"] == len(expected) > 5
    stored = dict(session.execute(
        sa.select(LabelQueueItem.item_key, LabelQueueItem.score)
        .where(LabelQueueItem.item_key.like("b:%"))
    ).all())
    assert stored == pytest.approx(expected, rel=1e-9)
    ranked = sorted(expected, key=expected.get, reverse=True)
    assert ranked[:3] == _greedy_batch(session)  # the greedy batch, in pick order
    for want in ranked[:3]:
        got = _served(session, user)
        assert got == want
        kind, number = parse_item_key(got)
        svc.submit_label(session, user, kind, number, V)


def test_activating_a_model_stores_its_scores(with_model):
    session = with_model
    model_id = active_model(session).id
    session.execute(sa.update(LabelQueueItem).values(score=9.0))  # stale: all replaced
    session.execute(sa.update(TrainedModel).values(active=False))
    session.commit()
    activate_model(session, model_id)
    _assert_scored_by_the_active_model(session)


def _assert_scored_by_the_active_model(session) -> None:
    session.rollback()
    session.expire_all()
    scores = dict(session.execute(
        sa.select(LabelQueueItem.item_key, LabelQueueItem.score)).all())
    assert {k: v for k, v in scores.items() if v} == pytest.approx(_variances(session))
    assert all(v == 0 for k, v in scores.items() if k.startswith("f:"))


def test_a_training_job_that_activates_its_model_stores_the_scores(
    with_model, session_factory, test_settings
):
    session = with_model
    before = active_model(session).id
    session.execute(sa.update(LabelQueueItem).values(score=0))
    session.commit()
    enqueue_training(session, kind="krr")
    settings = test_settings.model_copy(update={"activate_only_if_not_worse": False})
    assert_succeeded(run_jobs(session_factory, settings, session))
    assert active_model(session).id != before
    _assert_scored_by_the_active_model(session)


def test_blends_generated_under_an_active_model_are_scored(
    with_model, session_factory, test_settings
):
    from app.services import blends as blend_service

    session = with_model
    known = set(session.scalars(sa.select(Blend.id)))
    blend_service.enqueue_blend_generation(session, count=6, seed=11, strategy="random")
    assert_succeeded(run_jobs(session_factory, test_settings, session))
    session.expire_all()
    new = set(session.scalars(sa.select(Blend.id).where(Blend.flagged.is_(False)))) - known
    assert new
    scores = dict(session.execute(
        sa.select(LabelQueueItem.item_key, LabelQueueItem.score)).all())
    assert all(scores[item_key("blend", b)] > 0 for b in new)
    _assert_scored_by_the_active_model(session)
