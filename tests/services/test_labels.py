"""Labelling service rules, on both databases."""

from __future__ import annotations

import threading

import pytest
import sqlalchemy as sa

from app.errors import InvalidInput, NotFound
from app.services import handout
from app.services import labels as svc
from app.services.project import update_project_settings
from app.tables import Blend, Label, LabelAssignment, LabelCount, LabelEvent, User
from tests.factories import BlendFactory, FragmentFactory, UserFactory

V = {"flow": 0.5, "weight": -1.0, "time": 2.5}


def test_out_of_range_and_missing_values(session):
    user, frag = UserFactory(), FragmentFactory()
    with pytest.raises(InvalidInput, match=r"flow must be in \[-3, 3\]"):
        svc.submit_label(session, user, "fragment", frag.id, {**V, "flow": -3.5})
    with pytest.raises(InvalidInput, match="time is required"):
        svc.submit_label(session, user, "fragment", frag.id, {"flow": 0, "weight": 0})
    with pytest.raises(NotFound):
        svc.submit_label(session, user, "blend", 123456, V)
    with pytest.raises(InvalidInput):
        svc.submit_label(session, user, "take", frag.id, V)
    assert session.scalar(sa.select(sa.func.count()).select_from(Label)) == 0


def test_progress_per_cluster(session):
    user = UserFactory()
    a, b = FragmentFactory(cluster=0), FragmentFactory(cluster=1)
    FragmentFactory(cluster=None)
    BlendFactory(fragment_i=a, fragment_j=b)  # a blend counts in fragment i's cluster
    svc.submit_label(session, user, "fragment", a.id, V)
    p = handout.progress_for(session, user.id, handout.labelable_items(session))
    assert (p.labelled, p.total) == (1, 4)  # 3 fragments and 1 blend
    clusters = {c.cluster: (c.labelled, c.total) for c in p.clusters}
    assert clusters == {0: (1, 2), 1: (0, 1)}


def test_fresh_items_prefer_those_needing_experts(session):
    u1, u2, u3 = UserFactory(), UserFactory(), UserFactory()
    f1, f2 = FragmentFactory(), FragmentFactory()
    update_project_settings(session, {"labels_per_item": 2, "repeat_share": 0.0})
    svc.submit_label(session, u1, "fragment", f1.id, V)
    svc.submit_label(session, u2, "fragment", f1.id, V)
    nxt = handout.next_item(session, u3)
    assert (nxt.item_type, nxt.item_id) == ("fragment", f2.id)  # f1 already has 2 experts


def test_items_held_by_others_count_as_in_progress(session):
    u1, u2 = UserFactory(), UserFactory()
    f1, f2 = FragmentFactory(), FragmentFactory()
    update_project_settings(session, {"labels_per_item": 1, "repeat_share": 0.0})
    first = handout.next_item(session, u1)
    second = handout.next_item(session, u2)
    assert {first.item_id, second.item_id} == {f1.id, f2.id}


def test_repeat_is_stored_separately_and_first_rating_kept(session):
    user = UserFactory()
    frags = [FragmentFactory() for _ in range(5)]
    update_project_settings(session, {"labels_per_item": 1, "repeat_share": 1.0})
    for f in frags:
        svc.submit_label(session, user, "fragment", f.id, V)
    nxt = handout.next_item(session, user)
    assert nxt is not None and nxt.item_id in {f.id for f in frags[:2]}
    assignment = session.scalar(sa.select(LabelAssignment).where(
        LabelAssignment.completed_at.is_(None)))
    assert assignment.is_repeat
    label, created = svc.submit_label(session, user, "fragment", nxt.item_id, {**V, "flow": -2})
    assert created and label.is_repeat
    first = session.scalar(sa.select(Label).where(
        Label.item_key == f"f:{nxt.item_id}", Label.is_repeat.is_(False)))
    assert first.flow == 0.5
    kinds = session.scalars(sa.select(LabelEvent.kind).order_by(LabelEvent.id)).all()
    assert kinds == ["submit"] * 5 + ["repeat"]
    # a later submission for the same item revises the first rating again
    label, created = svc.submit_label(session, user, "fragment", nxt.item_id, {**V, "flow": 1})
    assert not created and not label.is_repeat and label.flow == 1


def test_repeat_share_zero_never_repeats(session):
    user = UserFactory()
    for _ in range(4):
        FragmentFactory()
    update_project_settings(session, {"repeat_share": 0.0})
    served = []
    while (nxt := handout.next_item(session, user)) is not None:
        served.append(nxt.item_id)
        svc.submit_label(session, user, nxt.item_type, nxt.item_id, V)
    assert len(served) == len(set(served)) == 4


def test_only_owner_or_admin_changes_a_label(session):
    owner, other = UserFactory(), UserFactory()
    admin = UserFactory(role="admin")
    frag = FragmentFactory()
    label, _ = svc.submit_label(session, owner, "fragment", frag.id, V)
    with pytest.raises(NotFound, match=f"label {label.id} does not exist"):
        svc.update_label(session, other, label.id, V)
    updated = svc.update_label(session, admin, label.id, {**V, "time": 0})
    assert updated.time == 0
    with pytest.raises(NotFound, match=f"annotator {owner.id} not found"):
        svc.list_labels(session, other, annotator_id=owner.id)
    items, total = svc.list_labels(session, other)
    assert (items, total) == ([], 0)


def test_same_expert_double_submit_concurrently_keeps_one_row(session_factory, session):
    user = UserFactory()
    frag = FragmentFactory()
    uid, fid = user.id, frag.id
    barrier = threading.Barrier(4)
    errors: list[BaseException] = []

    def work(flow: float) -> None:
        with session_factory() as s:
            me = s.get(User, uid)
            barrier.wait()
            try:
                svc.submit_label(s, me, "fragment", fid, {**V, "flow": flow})
            except BaseException as exc:  # noqa: BLE001 - collected and asserted below
                errors.append(exc)

    threads = [threading.Thread(target=work, args=(f,)) for f in (-1.0, 0.0, 1.0, 2.0)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    session.rollback()
    rows = session.scalars(sa.select(Label)).all()
    assert len(rows) == 1 and rows[0].flow in {-1.0, 0.0, 1.0, 2.0}
    assert session.scalar(sa.select(sa.func.count()).select_from(LabelEvent)) == 4


def test_training_labels_exclude_repeats_and_estimates(session):
    user = UserFactory()
    frag = FragmentFactory()
    svc.submit_label(session, user, "fragment", frag.id, V)
    svc.upsert_estimate(session, "fragment", frag.id, V)
    session.commit()
    assert [lb.source for lb in svc.training_labels(session)] == ["expert"]
    both = svc.training_labels(session, include_estimates=True)
    assert sorted(lb.source for lb in both) == ["estimate", "expert"]
    svc.upsert_estimate(session, "fragment", frag.id, {**V, "flow": -1})
    session.commit()
    assert len(svc.training_labels(session, include_estimates=True)) == 2


def test_the_database_keeps_one_estimate_per_item(session):
    frag = FragmentFactory()
    svc.upsert_estimate(session, "fragment", frag.id, V)
    session.commit()
    session.add(Label(annotator_id=None, source="estimate", item_key=f"f:{frag.id}",
                      fragment_id=frag.id, flow=0, weight=0, time=0))
    with pytest.raises(sa.exc.IntegrityError):
        session.commit()
    session.rollback()
    n = sa.select(sa.func.count()).select_from(Label).where(Label.source == "estimate")
    assert session.scalar(n) == 1


def test_estimate_inserted_concurrently_is_updated(session, session_factory, monkeypatch):
    """Another writer stores the item's estimate between our look-up and our insert: the
    insert is undone to a savepoint and their row gets our values."""
    frag = FragmentFactory()
    session.commit()
    with session_factory() as other:
        svc.upsert_estimate(other, "fragment", frag.id, {**V, "flow": -2.0})
        other.commit()
    real_scalar = session.scalar
    calls = []

    def stale_first_lookup(statement, *args, **kwargs):
        calls.append(statement)
        return None if len(calls) == 1 else real_scalar(statement, *args, **kwargs)

    monkeypatch.setattr(session, "scalar", stale_first_lookup)
    label = svc.upsert_estimate(session, "fragment", frag.id, V)
    session.commit()
    monkeypatch.undo()
    rows = session.scalars(sa.select(Label).where(Label.source == "estimate")).all()
    assert [r.id for r in rows] == [label.id]
    assert (rows[0].flow, rows[0].weight, rows[0].time) == (V["flow"], V["weight"], V["time"])


def _counts(session) -> dict[str, int]:
    session.expire_all()
    stored = {k: n for k, n in session.execute(sa.select(LabelCount.item_key, LabelCount.n))}
    return {k: n for k, n in stored.items() if n}


def _first_ratings(session) -> dict[str, int]:
    rows = session.execute(
        sa.select(Label.item_key, sa.func.count())
        .where(Label.source == "expert", Label.is_repeat.is_(False))
        .group_by(Label.item_key)
    )
    return dict(rows.all())


def test_label_counts_follow_every_write(session):
    """The triggers keep label_counts equal to a fresh count of first expert ratings,
    through submissions, revisions, repeats, estimates, deletions and cascades."""
    a, b, c = UserFactory(), UserFactory(), UserFactory()
    f1, f2 = FragmentFactory(), FragmentFactory()
    blend = BlendFactory(fragment_i=f1, fragment_j=f2)
    for user in (a, b, c):
        svc.submit_label(session, user, "fragment", f1.id, V)
    svc.submit_label(session, a, "fragment", f1.id, {**V, "flow": 1.0})  # a revision
    svc.submit_label(session, a, "blend", blend.id, V)
    svc.submit_label(session, b, "blend", blend.id, V)
    svc.upsert_estimate(session, "fragment", f2.id, V)
    session.add(Label(annotator_id=c.id, source="expert", is_repeat=True, item_key=f"f:{f1.id}",
                      fragment_id=f1.id, flow=0, weight=0, time=0))
    session.commit()
    assert _counts(session) == _first_ratings(session) == {f"f:{f1.id}": 3, f"b:{blend.id}": 2}
    own = session.scalar(sa.select(Label).where(Label.annotator_id == b.id,
                                                Label.item_key == f"f:{f1.id}"))
    svc.delete_label(session, b, own.id)
    assert _counts(session) == {f"f:{f1.id}": 2, f"b:{blend.id}": 2}
    session.delete(session.get(User, c.id))  # cascades to c's labels
    session.commit()
    assert _counts(session) == {f"f:{f1.id}": 1, f"b:{blend.id}": 2}
    session.execute(sa.update(Label).where(Label.annotator_id == a.id,
                                           Label.item_key == f"f:{f1.id}").values(is_repeat=True))
    session.commit()
    assert _counts(session) == {f"b:{blend.id}": 2}
    session.execute(sa.delete(Blend).where(Blend.id == blend.id))  # cascades to its labels
    session.commit()
    assert _counts(session) == _first_ratings(session) == {}


def test_stale_assignments_stop_holding_items(session):
    from datetime import timedelta

    from app.tables.base import utcnow

    u1, u2 = UserFactory(), UserFactory()
    FragmentFactory(), FragmentFactory()
    update_project_settings(session, {"labels_per_item": 1, "repeat_share": 0.0})
    handout.next_item(session, u1)
    assert len(handout._held_by_others(session, u2.id)) == 1
    row = session.scalar(sa.select(LabelAssignment))
    row.created_at = utcnow() - timedelta(seconds=handout.ASSIGNMENT_HOLD_S + 60)
    session.commit()
    assert handout._held_by_others(session, u2.id) == {}


def test_repeat_share_is_roughly_respected(session):
    user = UserFactory()
    for _ in range(60):
        FragmentFactory()
    update_project_settings(session, {"labels_per_item": 1, "repeat_share": 0.2})
    served = repeats = 0
    while (nxt := handout.next_item(session, user)) is not None:
        label, _ = svc.submit_label(session, user, nxt.item_type, nxt.item_id, V)
        served += 1
        repeats += label.is_repeat
    assert served == 60 + repeats
    # about one in five served items is a repeat, not runs of them
    assert 5 <= repeats <= 25, repeats


def _statements(session, fn):
    """Run ``fn()``; return the SQL statements it sent and the rows they returned."""
    engine = session.get_bind()
    sent: list[str] = []

    def count(conn, cursor, statement, params, context, executemany):
        sent.append(statement.split(None, 1)[0].upper())

    sa.event.listen(engine, "before_cursor_execute", count)
    try:
        result = fn()
    finally:
        sa.event.remove(engine, "before_cursor_execute", count)
    return result, sent


def test_request_paths_use_a_few_statements_whatever_the_item_count(session):
    user, other = UserFactory(), UserFactory()
    frags = [FragmentFactory(cluster=i % 3) for i in range(40)]
    update_project_settings(session, {"labels_per_item": 2, "repeat_share": 0.0})
    for f in frags[:10]:
        svc.submit_label(session, other, "fragment", f.id, V)
    nxt, fresh = _statements(session, lambda: handout.next_item(session, user))
    # settings, open assignment and counts (one row), fresh choice (one WITH statement),
    # insert, progress
    assert fresh == ["SELECT", "WITH", "INSERT", "SELECT"]
    assert nxt.item_id in {f.id for f in frags[:10]}  # items with a label come first
    assert (nxt.progress.labelled, nxt.progress.total) == (0, 40)
    again, reread = _statements(session, lambda: handout.next_item(session, user))
    assert (again.item_id, reread) == (nxt.item_id, ["SELECT", "SELECT"])  # state, progress
    (label, created), submit = _statements(
        session, lambda: svc.submit_label(session, user, nxt.item_type, nxt.item_id, V)
    )
    # the item, its open assignment and the own first rating (one row); count the own row's
    # version up, returning it (takes the write lock before the clock is read); insert the
    # label, close the assignment, the event
    assert created and submit == ["SELECT", "UPDATE", "INSERT", "UPDATE", "INSERT"]


def _open_assignments(session, user) -> list[tuple[str, bool]]:
    return [tuple(r) for r in session.execute(
        sa.select(LabelAssignment.item_key, LabelAssignment.is_repeat)
        .where(LabelAssignment.annotator_id == user.id, LabelAssignment.completed_at.is_(None))
        .order_by(LabelAssignment.id)
    )]


def test_undoing_a_hidden_repeat_keeps_the_first_rating_and_stores_the_repeat_again(session):
    user = UserFactory()
    frags = [FragmentFactory() for _ in range(5)]
    update_project_settings(session, {"labels_per_item": 1, "repeat_share": 1.0})
    for _ in range(4):
        nxt = handout.next_item(session, user)
        svc.submit_label(session, user, nxt.item_type, nxt.item_id, V)
    repeat = handout.next_item(session, user)
    key = f"f:{repeat.item_id}"
    label, created = svc.submit_label(session, user, "fragment", repeat.item_id,
                                      {**V, "flow": -2})
    assert created and label.is_repeat
    following = handout.next_item(session, user)
    assert following.item_id != repeat.item_id

    svc.delete_label(session, user, label.id)  # the expert presses U on the repeat
    assert _open_assignments(session, user) == [(key, True), (f"f:{following.item_id}", False)]
    again, created = svc.submit_label(session, user, "fragment", repeat.item_id,
                                      {**V, "flow": 1.5})
    assert created and again.is_repeat and again.flow == 1.5
    rows = session.execute(sa.select(Label.is_repeat, Label.flow).where(
        Label.item_key == key).order_by(Label.is_repeat)).all()
    assert [tuple(r) for r in rows] == [(False, 0.5), (True, 1.5)]  # the first rating kept
    # the clip handed out before the undo is next again
    assert handout.next_item(session, user).item_id == following.item_id
    assert len(frags) == 5


def test_skip_after_undo_skips_the_undone_clip(session):
    user = UserFactory()
    a, b, c = FragmentFactory(), FragmentFactory(), FragmentFactory()
    update_project_settings(session, {"labels_per_item": 1, "repeat_share": 0.0})
    first = handout.next_item(session, user)
    label, _ = svc.submit_label(session, user, first.item_type, first.item_id, V)
    following = handout.next_item(session, user)
    svc.delete_label(session, user, label.id)
    handout.skip_item(session, user, first.item_type, first.item_id)  # was a 409 before
    assert handout.next_item(session, user).item_id == following.item_id
    assert session.scalar(sa.select(sa.func.count()).select_from(Label)) == 0
    assert {a.id, b.id, c.id} >= {first.item_id, following.item_id}


def test_an_admin_deleting_an_experts_label_hands_nothing_out(session):
    expert, admin = UserFactory(), UserFactory(role="admin")
    f = FragmentFactory()
    label, _ = svc.submit_label(session, expert, "fragment", f.id, V)
    svc.delete_label(session, admin, label.id)
    assert _open_assignments(session, expert) == []


def test_concurrent_revisions_leave_the_newest_acknowledged_write(session_factory, session):
    """Many threads of one expert revise one item: the stored row is the last write the
    server acknowledged, by version and by time."""
    user, frag = UserFactory(), FragmentFactory()
    user_id, frag_id = user.id, frag.id
    svc.submit_label(session, user, "fragment", frag_id, V)
    acks: list[tuple[int, object, float]] = []
    errors: list[BaseException] = []
    start = threading.Barrier(6)

    def revise(n: int) -> None:
        try:
            start.wait(10)
            with session_factory() as s:
                me = s.get(User, user_id)
                for k in range(8):
                    flow = round(-3 + (n * 8 + k) * 0.1, 1)
                    label, _ = svc.submit_label(s, me, "fragment", frag_id, {**V, "flow": flow})
                    acks.append((label.version, label.updated_at, flow))
        except BaseException as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    threads = [threading.Thread(target=revise, args=(n,)) for n in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert not errors, errors
    assert len(acks) == 48
    versions = sorted(a[0] for a in acks)
    assert versions == list(range(2, 50))  # every write counted once, none lost
    newest = max(acks)
    assert newest[1] == max(a[1] for a in acks)  # the highest version has the latest time
    session.expire_all()
    row = session.scalar(sa.select(Label).where(Label.item_key == f"f:{frag_id}"))
    assert (row.version, row.flow) == (newest[0], newest[2])
    assert row.updated_at == newest[1]
