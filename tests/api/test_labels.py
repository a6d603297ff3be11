"""Labelling API: next item, submit/revise/undo, visibility, agreement, concurrency."""

from __future__ import annotations

import threading

import httpx
import pytest
import sqlalchemy as sa

from app.services.labels import upsert_estimate
from app.tables import Label, LabelAssignment, LabelEvent
from tests.dbfixtures import make_user
from tests.factories import BlendFactory, FragmentFactory, LabelFactory

VALUES = {"flow": 1.0, "weight": -0.5, "time": 2.0}


def _count(session, model, *where) -> int:
    session.rollback()
    return session.scalar(sa.select(sa.func.count()).select_from(model).where(*where))


def _submit(client, who, item_type, item_id, **values):
    body = {"item_type": item_type, "item_id": item_id, **VALUES, **values}
    return client.post("/api/v1/labels", json=body, headers=who.headers)


def test_next_item_is_blind_and_stable(client, expert):
    frag = FragmentFactory(cluster=3)
    r = client.get("/api/v1/labels/next", headers=expert.headers)
    assert r.status_code == 200
    assert r.json() == {
        "item": {"item_type": "fragment", "item_id": frag.id},
        "motion_url": f"/api/v1/fragments/{frag.id}/motion",
        "estimate": None,
        "progress": {
            "labelled": 0,
            "total": 1,
            "clusters": [{"cluster": 3, "labelled": 0, "total": 1}],
        },
    }
    again = client.get("/api/v1/labels/next", headers=expert.headers)
    assert again.json() == r.json()  # the open assignment is handed out again


def test_next_blend_reveals_no_alpha(client, expert):
    blend = BlendFactory(alpha=0.3)
    seen = set()
    for _ in range(3):
        r = client.get("/api/v1/labels/next", headers=expert.headers)
        assert r.status_code == 200
        body = r.json()
        assert "alpha" not in r.text and "fragment_i" not in r.text
        seen.add((body["item"]["item_type"], body["item"]["item_id"]))
        _submit(client, expert, body["item"]["item_type"], body["item"]["item_id"])
    assert ("blend", blend.id) in seen
    assert client.get("/api/v1/labels/next", headers=expert.headers).status_code == 204


def test_flagged_blends_are_not_labelled(client, expert):
    BlendFactory(flagged=True)
    r = client.get("/api/v1/labels/next", headers=expert.headers)
    assert r.json()["item"]["item_type"] == "fragment"
    assert r.json()["progress"]["total"] == 2


def test_submit_then_resubmit_revises(client, expert, session):
    frag = FragmentFactory()
    r = _submit(client, expert, "fragment", frag.id, time_spent_s=4.5)
    assert r.status_code == 201
    body = r.json()
    assert set(body) == {"id", "item_type", "item_id", "flow", "weight", "time", "source",
                         "annotator_id", "time_spent_s", "version", "created_at",
                         "updated_at"}
    assert (body["item_type"], body["item_id"], body["source"]) == ("fragment", frag.id, "expert")
    assert (body["flow"], body["weight"], body["time"]) == (1.0, -0.5, 2.0)
    assert body["annotator_id"] == expert.id and body["time_spent_s"] == 4.5
    assert body["version"] == 1
    r2 = _submit(client, expert, "fragment", frag.id, flow=-3.0)
    assert r2.status_code == 200
    assert r2.json()["id"] == body["id"] and r2.json()["flow"] == -3.0
    assert r2.json()["version"] == 2
    assert _count(session, Label) == 1
    kinds = session.scalars(sa.select(LabelEvent.kind).order_by(LabelEvent.id)).all()
    assert kinds == ["submit", "revise"]


@pytest.mark.parametrize(
    "change, fragment",
    [
        ({"flow": 3.01}, "body.flow"),
        ({"weight": -4}, "body.weight"),
        ({"time": "fast"}, "body.time"),
        ({"item_type": "take"}, "body.item_type"),
        ({"item_id": 0}, "body.item_id"),
        ({"time_spent_s": -1}, "body.time_spent_s"),
    ],
)
def test_bad_label_bodies_write_nothing(client, expert, session, change, fragment):
    frag = FragmentFactory()
    body = {"item_type": "fragment", "item_id": frag.id, **VALUES, **change}
    r = client.post("/api/v1/labels", json=body, headers=expert.headers)
    assert r.status_code == 422
    assert r.json()["code"] == "validation_error"
    assert r.json()["detail"].startswith(fragment)
    assert _count(session, Label) == 0 and _count(session, LabelEvent) == 0


def test_nan_and_missing_fields(client, expert, session):
    frag = FragmentFactory()
    r = client.post(
        "/api/v1/labels",
        content=b'{"item_type": "fragment", "item_id": %d, "flow": NaN, "weight": 0, "time": 0}'
        % frag.id,
        headers={**expert.headers, "Content-Type": "application/json"},
    )
    assert r.status_code == 422
    r = client.post("/api/v1/labels", json={"item_type": "fragment"}, headers=expert.headers)
    assert r.status_code == 422
    assert _count(session, Label) == 0


def test_unknown_item_is_404(client, expert, session):
    r = _submit(client, expert, "blend", 987654)
    assert r.status_code == 404
    assert r.json() == {"code": "not_found", "detail": "blend 987654 does not exist"}
    assert _count(session, Label) == 0


def test_client_role_cannot_label(client, client_user, session):
    frag = FragmentFactory()
    assert _submit(client, client_user, "fragment", frag.id).status_code == 403
    assert client.get("/api/v1/labels/next", headers=client_user.headers).status_code == 403
    assert _count(session, Label) == 0


def test_experts_see_and_change_only_their_own(client, expert, expert2, admin, session):
    frag = FragmentFactory()
    mine = _submit(client, expert, "fragment", frag.id).json()
    theirs = _submit(client, expert2, "fragment", frag.id, flow=-1).json()
    r = client.get("/api/v1/labels", headers=expert.headers)
    assert [lb["id"] for lb in r.json()["items"]] == [mine["id"]] and r.json()["total"] == 1
    r = client.get(f"/api/v1/labels?annotator_id={expert2.id}", headers=expert.headers)
    assert r.status_code == 404 and r.json()["code"] == "not_found"
    r = client.put(f"/api/v1/labels/{theirs['id']}", json=VALUES, headers=expert.headers)
    assert r.status_code == 404 and r.json()["code"] == "not_found"
    r = client.delete(f"/api/v1/labels/{theirs['id']}", headers=expert.headers)
    assert r.status_code == 404
    assert session.get(Label, theirs["id"]).flow == -1
    r = client.get(f"/api/v1/labels?item_type=fragment&item_id={frag.id}", headers=admin.headers)
    assert r.json()["total"] == 2
    r = client.get(f"/api/v1/labels?annotator_id={expert2.id}", headers=admin.headers)
    assert [lb["id"] for lb in r.json()["items"]] == [theirs["id"]]


def test_put_and_delete_own_label(client, expert, session):
    frag = FragmentFactory()
    label = _submit(client, expert, "fragment", frag.id).json()
    r = client.put(
        f"/api/v1/labels/{label['id']}",
        json={"flow": 0.25, "weight": 0, "time": -2},
        headers=expert.headers,
    )
    assert r.status_code == 200
    assert (r.json()["flow"], r.json()["weight"], r.json()["time"]) == (0.25, 0.0, -2.0)
    r = client.put(
        f"/api/v1/labels/{label['id']}", json={"flow": 9, "weight": 0, "time": 0},
        headers=expert.headers,
    )
    assert r.status_code == 422
    assert session.get(Label, label["id"]).flow == 0.25
    assert client.delete(f"/api/v1/labels/{label['id']}", headers=expert.headers).status_code == 204
    assert _count(session, Label) == 0
    kinds = session.scalars(sa.select(LabelEvent.kind).order_by(LabelEvent.id)).all()
    assert kinds == ["submit", "revise", "delete"]
    assert client.delete(f"/api/v1/labels/{label['id']}", headers=expert.headers).status_code == 404
    r = client.put("/api/v1/labels/77777", json=VALUES, headers=expert.headers)
    assert r.status_code == 404


def test_estimate_only_when_asked_and_shown(client, admin, expert, session):
    frag = FragmentFactory()
    upsert_estimate(session, "fragment", frag.id, {"flow": 0.5, "weight": 1.5, "time": -1})
    session.commit()
    r = client.get("/api/v1/labels/next?with_estimate=true", headers=expert.headers)
    assert r.json()["estimate"] is None  # the project hides estimates by default
    client.put("/api/v1/project", json={"show_estimates": True}, headers=admin.headers)
    r = client.get("/api/v1/labels/next", headers=expert.headers)
    assert r.json()["estimate"] is None  # not asked
    r = client.get("/api/v1/labels/next?with_estimate=true", headers=expert.headers)
    assert r.json()["estimate"] == {"flow": 0.5, "weight": 1.5, "time": -1.0}
    r = client.get("/api/v1/labels?source=estimate", headers=admin.headers)
    assert r.json()["total"] == 1 and r.json()["items"][0]["annotator_id"] is None


def test_labels_per_item_spreads_experts(client, admin, expert, expert2, session):
    f1, f2, f3 = FragmentFactory(), FragmentFactory(), FragmentFactory()
    client.put("/api/v1/project", json={"labels_per_item": 2, "repeat_share": 0},
               headers=admin.headers)
    first = client.get("/api/v1/labels/next", headers=expert.headers).json()["item"]["item_id"]
    _submit(client, expert, "fragment", first)
    # expert2 is sent to the item that already has one label (it needs a second expert)
    second = client.get("/api/v1/labels/next", headers=expert2.headers).json()["item"]["item_id"]
    assert second == first
    assert {f1.id, f2.id, f3.id} >= {first}


def test_hidden_repeats_feed_retest(client, admin, expert, session):
    frags = [FragmentFactory() for _ in range(8)]
    client.put("/api/v1/project", json={"repeat_share": 1.0, "labels_per_item": 1},
               headers=admin.headers)
    served = []
    for _ in range(30):
        r = client.get("/api/v1/labels/next", headers=expert.headers)
        if r.status_code == 204:
            break
        item = r.json()["item"]
        served.append(item["item_id"])
        _submit(client, expert, item["item_type"], item["item_id"], flow=len(served) % 3 - 1)
    assert set(served) == {f.id for f in frags}
    assert len(served) > len(frags)  # some items came back as hidden repeats
    repeats = _count(session, Label, Label.is_repeat.is_(True))
    assert repeats == len(served) - len(frags)
    assert _count(session, Label, Label.is_repeat.is_(False)) == len(frags)
    r = client.get("/api/v1/labels", headers=expert.headers)
    assert r.json()["total"] == len(frags)  # repeats stay hidden from the expert
    report = client.get("/api/v1/labels/agreement", headers=admin.headers).json()
    me = [e for e in report["experts"] if e["annotator_id"] == expert.id][0]
    assert me["n_labels"] == len(frags) and me["n_repeats"] == repeats
    assert set(me["retest"]) == {"flow", "weight", "time"}


def test_agreement_report(client, admin, expert, expert2, session):
    frags = [FragmentFactory() for _ in range(4)]
    for i, f in enumerate(frags):
        LabelFactory(fragment=f, annotator=_user(session, expert),
                     flow=i - 1.5, weight=i * 0.5, time=1.0 + (i % 2))
        LabelFactory(fragment=f, annotator=_user(session, expert2),
                     flow=i - 1.4, weight=i * 0.5 + 0.1, time=1.0)
    r = client.get("/api/v1/labels/agreement", headers=admin.headers)
    assert r.status_code == 200
    body = r.json()
    assert set(body["factors"]) == {"flow", "weight", "time"}
    flow = body["factors"]["flow"]
    assert flow["n_items"] == 4 and flow["icc_items"] == 4 and flow["icc_raters"] == 2
    assert flow["icc"] > 0.95 and flow["krippendorff_alpha"] > 0.95
    assert body["factors"]["time"]["icc"] < flow["icc"]
    assert [e["name"] for e in body["experts"]] == ["expert1", "expert2"]
    # the calibration training applies: expert2 rates flow 0.1 higher, weight 0.1 higher
    one, two = body["experts"]
    assert one["calibrated"] and two["calibrated"] and one["n_shared"] == 4
    assert one["bias"]["flow"] == pytest.approx(-0.05, abs=1e-6)
    assert two["bias"]["flow"] == pytest.approx(0.05, abs=1e-6)
    assert two["bias"]["weight"] == pytest.approx(0.05, abs=1e-6)
    assert one["scale"]["flow"] == pytest.approx(1.0, abs=1e-6)
    assert set(one["scale"]) == {"flow", "weight", "time"}
    assert client.get("/api/v1/labels/agreement", headers=expert.headers).status_code == 403


def _user(session, who):
    from app.tables import User

    return session.get(User, who.id)


def _concurrent_submissions(url: str, tokens: list[str], item_id: int) -> list[int]:
    barrier = threading.Barrier(len(tokens))
    statuses: list[int] = []
    lock = threading.Lock()

    def work(i: int, token: str) -> None:
        with httpx.Client(base_url=url, timeout=60) as http:
            barrier.wait()
            r = http.post(
                "/api/v1/labels",
                json={"item_type": "fragment", "item_id": item_id,
                      "flow": (i % 7) - 3, "weight": 0.1 * i - 1, "time": 0},
                headers={"Authorization": f"Bearer {token}"},
            )
            with lock:
                statuses.append(r.status_code)

    threads = [threading.Thread(target=work, args=(i, t)) for i, t in enumerate(tokens)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return statuses


@pytest.mark.slow
def test_twenty_parallel_submissions_all_stored(live_server, session_factory, session):
    frag = FragmentFactory()
    experts = [make_user(session_factory, f"par{i}", "expert") for i in range(20)]
    statuses = _concurrent_submissions(live_server, [e.token for e in experts], frag.id)
    assert sorted(statuses) == [201] * 20
    rows = session.execute(sa.select(Label.annotator_id, Label.flow, Label.weight)).all()
    assert len(rows) == 20
    by_user = {a: (f, w) for a, f, w in rows}
    for i, e in enumerate(experts):
        assert by_user[e.id] == (pytest.approx((i % 7) - 3), pytest.approx(0.1 * i - 1))
    assert _count(session, LabelEvent) == 20


# --- skip -------------------------------------------------------------------------------


def _skip(client, who, item_type, item_id):
    body = {"item_type": item_type, "item_id": item_id}
    return client.post("/api/v1/labels/skip", json=body, headers=who.headers)


def _open_assignments(session, who) -> list[tuple[str, bool]]:
    session.rollback()
    rows = session.execute(
        sa.select(LabelAssignment.item_key, LabelAssignment.skipped_at.is_not(None))
        .where(LabelAssignment.annotator_id == who.id, LabelAssignment.completed_at.is_(None))
    ).all()
    return [(key, skipped) for key, skipped in rows]


def test_skip_hands_out_another_item_and_writes_no_label(client, admin, expert, session):
    frags = [FragmentFactory() for _ in range(3)]
    client.put("/api/v1/project", json={"repeat_share": 0}, headers=admin.headers)
    first = client.get("/api/v1/labels/next", headers=expert.headers).json()["item"]
    r = _skip(client, expert, first["item_type"], first["item_id"])
    assert r.status_code == 204 and r.content == b""
    session.rollback()
    row = session.scalar(sa.select(LabelAssignment).where(
        LabelAssignment.item_key == f"f:{first['item_id']}"))
    assert row.completed_at is not None and row.skipped_at == row.completed_at
    assert _count(session, Label) == 0 and _count(session, LabelEvent) == 0
    nxt = client.get("/api/v1/labels/next", headers=expert.headers).json()
    assert nxt["item"] != first
    assert nxt["progress"]["labelled"] == 0  # skipping is not labelling
    assert _open_assignments(session, expert) == [(f"f:{nxt['item']['item_id']}", False)]
    # skipped items come back only after every other item: label the rest, then it returns
    served = [nxt["item"]["item_id"]]
    _submit(client, expert, "fragment", served[0])
    third = client.get("/api/v1/labels/next", headers=expert.headers).json()["item"]["item_id"]
    assert third not in (first["item_id"], served[0])
    _submit(client, expert, "fragment", third)
    back = client.get("/api/v1/labels/next", headers=expert.headers).json()["item"]
    assert back == first
    assert {f.id for f in frags} == {first["item_id"], served[0], third}


def test_skipped_items_come_back_longest_skipped_first(client, admin, expert, session):
    [FragmentFactory() for _ in range(3)]
    client.put("/api/v1/project", json={"repeat_share": 0}, headers=admin.headers)
    order = []
    for _ in range(3):
        item = client.get("/api/v1/labels/next", headers=expert.headers).json()["item"]
        order.append(item["item_id"])
        assert _skip(client, expert, "fragment", item["item_id"]).status_code == 204
    assert len(set(order)) == 3
    again = client.get("/api/v1/labels/next", headers=expert.headers).json()["item"]["item_id"]
    assert again == order[0]


def test_a_skipped_item_still_goes_to_other_experts(client, admin, expert, expert2, session):
    frags = {FragmentFactory().id, FragmentFactory().id}
    client.put("/api/v1/project", json={"repeat_share": 0, "labels_per_item": 1},
               headers=admin.headers)
    skipped = client.get("/api/v1/labels/next", headers=expert.headers).json()["item"]["item_id"]
    assert _skip(client, expert, "fragment", skipped).status_code == 204
    held = client.get("/api/v1/labels/next", headers=expert.headers).json()["item"]["item_id"]
    assert {skipped, held} == frags
    # the skipped item is no longer held by expert1; the one they now hold is
    theirs = client.get("/api/v1/labels/next", headers=expert2.headers).json()["item"]["item_id"]
    assert theirs == skipped
    assert _count(session, LabelAssignment, LabelAssignment.completed_at.is_(None)) == 2


@pytest.mark.parametrize("who", ["expert", "admin"])
def test_skip_errors_write_nothing(client, admin, expert, expert2, session, who):
    caller = {"expert": expert, "admin": admin}[who]
    frag, other = FragmentFactory(), FragmentFactory()
    client.put("/api/v1/project", json={"repeat_share": 0}, headers=admin.headers)
    held = client.get("/api/v1/labels/next", headers=caller.headers).json()["item"]["item_id"]
    free = other.id if held == frag.id else frag.id
    before = _open_assignments(session, caller)

    r = _skip(client, caller, "fragment", 987654)
    assert r.status_code == 404
    assert r.json() == {"code": "not_found", "detail": "fragment 987654 does not exist"}
    r = _skip(client, caller, "blend", 987654)
    assert r.status_code == 404
    r = _skip(client, caller, "fragment", free)  # exists, but not handed to the caller
    assert r.status_code == 409
    assert r.json()["code"] == "not_assigned"
    assert f"fragment {free} is not assigned to user" in r.json()["detail"]
    r = _skip(client, expert2, "fragment", held)  # someone else's assignment
    assert r.status_code == 409
    r = client.post("/api/v1/labels/skip", json={"item_type": "take", "item_id": held},
                    headers=caller.headers)
    assert r.status_code == 422
    assert client.post("/api/v1/labels/skip", json={"item_type": "fragment", "item_id": held}
                       ).status_code == 401

    assert _open_assignments(session, caller) == before == [(f"f:{held}", False)]
    assert _count(session, LabelAssignment, LabelAssignment.skipped_at.is_not(None)) == 0
    assert _count(session, Label) == 0 and _count(session, LabelEvent) == 0
    again = client.get("/api/v1/labels/next", headers=caller.headers).json()["item"]["item_id"]
    assert again == held
    # skipping twice: the second time nothing is assigned any more
    assert _skip(client, caller, "fragment", held).status_code == 204
    assert _skip(client, caller, "fragment", held).status_code == 409


def test_client_role_cannot_skip(client, client_user, session):
    frag = FragmentFactory()
    assert _skip(client, client_user, "fragment", frag.id).status_code == 403
    assert _count(session, LabelAssignment) == 0


def test_skipping_a_hidden_repeat_moves_on(client, admin, expert, session):
    frags = [FragmentFactory() for _ in range(6)]
    client.put("/api/v1/project", json={"repeat_share": 1.0, "labels_per_item": 1},
               headers=admin.headers)
    for f in frags[:5]:
        _submit(client, expert, "fragment", f.id)
    repeat = client.get("/api/v1/labels/next", headers=expert.headers).json()["item"]
    assert repeat["item_id"] in {f.id for f in frags[:2]}  # a hidden repeat
    assert _skip(client, expert, "fragment", repeat["item_id"]).status_code == 204
    nxt = client.get("/api/v1/labels/next", headers=expert.headers).json()["item"]
    assert nxt != repeat
    assert _count(session, Label, Label.is_repeat.is_(True)) == 0


def test_a_revision_from_an_older_copy_is_refused(client, expert):
    frag = FragmentFactory()
    first = _submit(client, expert, "fragment", frag.id).json()
    url = f"/api/v1/labels/{first['id']}"
    values = {"flow": 0.5, "weight": 0.5, "time": 0.5}
    r = client.put(url, json=values, headers={**expert.headers, "If-Match": '"1"'})
    assert (r.status_code, r.json()["version"]) == (200, 2)
    stale = client.put(url, json={**values, "flow": -2.0},
                       headers={**expert.headers, "If-Match": "1"})
    assert stale.status_code == 409 and stale.json()["code"] == "version_mismatch"
    assert "now version 2" in stale.json()["detail"]
    bad = client.put(url, json=values, headers={**expert.headers, "If-Match": "soon"})
    assert bad.status_code == 422
    kept = client.get("/api/v1/labels", params={"item_type": "fragment", "item_id": frag.id},
                      headers=expert.headers).json()["items"]
    assert [(x["flow"], x["version"]) for x in kept] == [(0.5, 2)]
    # without If-Match a revision simply counts up
    r = client.put(url, json={**values, "time": -1.0}, headers=expert.headers)
    assert (r.status_code, r.json()["version"]) == (200, 3)
