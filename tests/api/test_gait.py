"""Gait-cycle suggestions of a take and accepting them as fragments (SQLite and PostgreSQL)."""

from __future__ import annotations

import pytest
import sqlalchemy as sa

from app.motion import bvh
from app.tables import Fragment
from tests.factories import FragmentFactory, TakeFactory
from tests.walker import walker

STRIDE_KEYS = {"start", "end", "n_frames", "duration", "foot", "confidence", "action_suggestion"}


@pytest.fixture(scope="module")
def walker_bvh() -> str:
    return bvh.dumps(walker(n_strides=6, period_s=1.2))


@pytest.fixture
def walk_take(walker_bvh):
    return TakeFactory(bvh_text=walker_bvh, name="walker_normal_001")


def _count(session) -> int:
    session.rollback()
    return session.scalar(sa.select(sa.func.count()).select_from(Fragment))


def _suggest(client, user, take_id, query=""):
    return client.get(f"/api/v1/takes/{take_id}/suggested-fragments{query}", headers=user.headers)


def test_suggested_strides_and_steps(client, admin, walk_take):
    r = _suggest(client, admin, walk_take.id)
    assert r.status_code == 200, r.text
    body = r.json()
    assert (body["take_id"], body["unit"], body["foot"], body["total"]) == (
        walk_take.id, "stride", "auto", 5)
    first = body["items"][0]
    assert set(first) == STRIDE_KEYS
    assert first["foot"] == "left" and first["action_suggestion"] == "walk-stride"
    assert abs(first["duration"] - 1.2) < 0.05 and first["confidence"] > 0.9
    assert first["n_frames"] == first["end"] - first["start"]
    assert all(a["end"] == b["start"] for a, b in zip(body["items"], body["items"][1:],
                                                     strict=False))
    steps = _suggest(client, admin, walk_take.id, "?unit=step").json()
    assert steps["total"] == 11 and steps["items"][0]["action_suggestion"] == "walk-step"
    assert _suggest(client, admin, walk_take.id, "?foot=both").json()["total"] == 10
    assert _suggest(client, admin, walk_take.id, "?foot=right").json()["total"] == 5
    assert _suggest(client, admin, walk_take.id, "?max_duration=1.0").json()["total"] == 0


def test_suggested_action_follows_the_take(client, admin, walker_bvh):
    back = TakeFactory(bvh_text=walker_bvh, name="dataset-1_walk-back_sad_001")
    assert _suggest(client, admin, back.id).json()["items"][0]["action_suggestion"] == (
        "walk-back-stride")
    named = TakeFactory(bvh_text=walker_bvh, name="x")
    FragmentFactory(take=named, action="stroll")
    assert _suggest(client, admin, named.id).json()["items"][0]["action_suggestion"] == (
        "stroll-stride")


def test_suggestion_errors(client, admin):
    take = TakeFactory(frames=30)  # a tiny take without legs
    assert _suggest(client, admin, take.id).json()["total"] == 0
    r = _suggest(client, admin, 999999)
    assert r.status_code == 404 and r.json()["code"] == "not_found"
    for query in ("?unit=hop", "?foot=middle", "?min_duration=0", "?max_duration=-1",
                  "?max_duration=abc"):
        r = _suggest(client, admin, take.id, query)
        assert r.status_code == 422, query
        assert r.json()["code"] == "validation_error", query
    r = _suggest(client, admin, take.id, "?min_duration=2&max_duration=1")
    assert r.status_code == 422 and r.json()["code"] == "invalid_input"
    assert "min_duration <= max_duration" in r.json()["detail"]
    assert client.get(f"/api/v1/takes/{take.id}/suggested-fragments").status_code == 401


def test_accept_all_suggestions_in_one_go_with_estimates(client, admin, session, walk_take):
    url = f"/api/v1/takes/{walk_take.id}/fragments/from-suggestions"
    r = client.post(url, json={"action": "walk-stride"}, headers=admin.headers)
    assert r.status_code == 201, r.text
    body = r.json()
    assert body["total"] == 5
    suggested = _suggest(client, admin, walk_take.id).json()["items"]
    assert [(f["start"], f["end"]) for f in body["items"]] == [
        (s["start"], s["end"]) for s in suggested]
    assert {f["action"] for f in body["items"]} == {"walk-stride"}
    assert all(set(f["estimate"]) == {"flow", "weight", "time"} for f in body["items"])
    assert _count(session) == 5
    # the same estimate as a fragment created one at a time (one estimation path)
    one = client.post(
        f"/api/v1/takes/{walk_take.id}/fragments",
        json={"start": body["items"][0]["start"], "end": body["items"][0]["end"],
              "action": "single"},
        headers=admin.headers,
    ).json()
    assert one["estimate"] == pytest.approx(body["items"][0]["estimate"])
    listed = client.get(f"/api/v1/fragments?take_id={walk_take.id}", headers=admin.headers)
    assert listed.json()["total"] == 6


def test_accepting_twice_is_refused_but_overlap_is_allowed(client, admin, session, walk_take):
    FragmentFactory(take=walk_take, action="walk")  # the whole take
    url = f"/api/v1/takes/{walk_take.id}/fragments/from-suggestions"
    r = client.post(url, json={"action": "walk-stride"}, headers=admin.headers)
    assert r.status_code == 201
    assert _count(session) == 6
    r = client.post(url, json={"action": "walk-stride"}, headers=admin.headers)
    assert r.status_code == 409 and r.json()["code"] == "fragment_exists"
    assert "nothing was created" in r.json()["detail"]
    assert _count(session) == 6
    # the left foot's strides exist; the right foot's overlap them by half and are welcome
    r = client.post(url, json={"action": "walk-stride", "foot": "right"}, headers=admin.headers)
    assert r.status_code == 201 and r.json()["total"] == 5
    assert _count(session) == 11


def test_accept_selected_suggestions(client, admin, session, walk_take):
    items = _suggest(client, admin, walk_take.id, "?unit=step").json()["items"]
    chosen = [{"start": s["start"], "end": s["end"]} for s in items[2:4]]
    url = f"/api/v1/takes/{walk_take.id}/fragments/from-suggestions"
    r = client.post(url, json={"action": "walk-step", "unit": "step", "ranges": chosen},
                    headers=admin.headers)
    assert r.status_code == 201, r.text
    assert [(f["start"], f["end"]) for f in r.json()["items"]] == [
        (c["start"], c["end"]) for c in chosen]
    assert _count(session) == 2


def test_bad_acceptances_write_nothing(client, admin, expert, session, walk_take):
    url = f"/api/v1/takes/{walk_take.id}/fragments/from-suggestions"
    first = _suggest(client, admin, walk_take.id).json()["items"][0]
    good = {"start": first["start"], "end": first["end"]}
    cases = [
        ({}, "validation_error"),
        ({"action": ""}, "validation_error"),
        ({"action": "w", "unit": "hop"}, "validation_error"),
        ({"action": "w", "ranges": []}, "validation_error"),
        ({"action": "w", "ranges": [{"start": 5, "end": 5}]}, "validation_error"),
        ({"action": "w", "min_duration": 0}, "validation_error"),
        ({"action": "   "}, "invalid_input"),
        ({"action": "w", "ranges": [good, {"start": 0, "end": 10}]}, "not_a_suggestion"),
        ({"action": "w", "ranges": [good, good]}, "invalid_input"),
        ({"action": "w", "unit": "step", "ranges": [good]}, "not_a_suggestion"),
        ({"action": "w", "max_duration": 1.0}, "no_gait_cycles"),
        ({"action": "w", "min_duration": 2, "max_duration": 1}, "invalid_input"),
    ]
    for body, code in cases:
        r = client.post(url, json=body, headers=admin.headers)
        assert r.status_code == 422, body
        assert r.json()["code"] == code, (body, r.json())
    assert client.post(url, json={"action": "w"}, headers=expert.headers).status_code == 403
    r = client.post("/api/v1/takes/999999/fragments/from-suggestions", json={"action": "w"},
                    headers=admin.headers)
    assert r.status_code == 404
    tiny = TakeFactory(frames=30)
    r = client.post(f"/api/v1/takes/{tiny.id}/fragments/from-suggestions",
                    json={"action": "w"}, headers=admin.headers)
    assert r.status_code == 422 and r.json()["code"] == "no_gait_cycles"
    assert _count(session) == 0
