"""Fragments: define on a take, list/filter, motion, BVH, delete."""

from __future__ import annotations

import numpy as np
import sqlalchemy as sa

from app.motion import bvh
from app.tables import Fragment, Label
from tests.factories import BlendFactory, FragmentFactory, LabelFactory, TakeFactory


def _count(session, model) -> int:
    session.rollback()
    return session.scalar(sa.select(sa.func.count()).select_from(model))


def test_create_range_and_whole(client, admin, session):
    take = TakeFactory(frames=30)
    r = client.post(
        f"/api/v1/takes/{take.id}/fragments",
        json={"start": 5, "end": 20, "action": "wave"},
        headers=admin.headers,
    )
    assert r.status_code == 201, r.text
    body = r.json()
    assert set(body) == {"id", "take_id", "start", "end", "n_frames", "action", "cluster",
                         "created_at", "estimate"}
    assert set(body["estimate"]) == {"flow", "weight", "time"}
    assert (body["take_id"], body["start"], body["end"], body["n_frames"]) == (take.id, 5, 20, 15)
    assert (body["action"], body["cluster"]) == ("wave", None)
    r = client.post(
        f"/api/v1/takes/{take.id}/fragments",
        json={"whole": True, "action": "all"},
        headers=admin.headers,
    )
    assert r.status_code == 201
    assert (r.json()["start"], r.json()["end"]) == (0, 30)
    assert _count(session, Fragment) == 2


def test_bad_fragment_bodies_write_nothing(client, admin, expert, session):
    take = TakeFactory(frames=30)
    url = f"/api/v1/takes/{take.id}/fragments"
    cases = [
        ({"start": 5, "end": 5, "action": "a"}, "validation_error"),
        ({"start": -1, "end": 5, "action": "a"}, "validation_error"),
        ({"start": 0, "end": 5}, "validation_error"),
        ({"start": 0, "end": 5, "action": ""}, "validation_error"),
        ({"whole": True, "start": 0, "end": 3, "action": "a"}, "validation_error"),
        ({"start": "a", "end": 5, "action": "a"}, "validation_error"),
        ({"action": "a"}, "validation_error"),
        ({"start": 0, "end": 31, "action": "a"}, "invalid_input"),
    ]
    for body, code in cases:
        r = client.post(url, json=body, headers=admin.headers)
        assert r.status_code == 422, body
        assert r.json()["code"] == code, body
    r = client.post(url, json={"whole": True, "action": "a"}, headers=expert.headers)
    assert r.status_code == 403
    r = client.post(
        "/api/v1/takes/999999/fragments", json={"whole": True, "action": "a"},
        headers=admin.headers,
    )
    assert r.status_code == 404
    assert _count(session, Fragment) == 0


def test_list_filters(client, client_user, expert):
    t1, t2 = TakeFactory(), TakeFactory()
    FragmentFactory(take=t1, action="walk", cluster=0)
    FragmentFactory(take=t1, action="run", cluster=1)
    FragmentFactory(take=t2, action="walk", cluster=1)
    assert client.get("/api/v1/fragments", headers=expert.headers).status_code == 403  # blind
    get = lambda q: client.get(f"/api/v1/fragments{q}", headers=client_user.headers).json()  # noqa: E731
    assert get("")["total"] == 3
    assert get(f"?take_id={t1.id}")["total"] == 2
    assert [f["action"] for f in get("?cluster=1")["items"]] == ["run", "walk"]
    assert get(f"?action=walk&take_id={t2.id}")["total"] == 1
    assert get("?limit=2")["total"] == 3 and len(get("?limit=2")["items"]) == 2


def test_fragment_motion_and_bvh(client, admin, client_user):
    take = TakeFactory(frames=20)
    frag = FragmentFactory(take=take, start=4, end=14)
    r = client.get(f"/api/v1/fragments/{frag.id}/motion", headers=client_user.headers)
    assert r.status_code == 200
    assert r.json()["n_frames"] == 10
    full = client.get(f"/api/v1/takes/{take.id}/motion", headers=admin.headers).json()
    n = full["n_joints"] * 3
    assert r.json()["positions"] == full["positions"][4 * n : 14 * n]
    r = client.get(f"/api/v1/fragments/{frag.id}/bvh", headers=client_user.headers)
    assert r.status_code == 200
    motion = bvh.parse(r.text)
    original = bvh.parse(take.original_bvh.decode()).slice(4, 14)
    assert motion.n_frames == 10
    np.testing.assert_allclose(motion.rotations, original.rotations, atol=1e-5)


def test_delete_fragment(client, admin, expert, session):
    frag = FragmentFactory()
    LabelFactory(fragment=frag)
    fid = frag.id
    assert client.delete(f"/api/v1/fragments/{fid}", headers=expert.headers).status_code == 403
    r = client.delete(f"/api/v1/fragments/{fid}", headers=admin.headers)
    assert r.status_code == 204
    assert _count(session, Fragment) == 0
    assert _count(session, Label) == 0
    r = client.delete(f"/api/v1/fragments/{fid}", headers=admin.headers)
    assert r.status_code == 404


def test_delete_fragment_used_by_blend_is_409(client, admin, session):
    blend = BlendFactory()
    r = client.delete(f"/api/v1/fragments/{blend.fragment_i_id}", headers=admin.headers)
    assert r.status_code == 409
    assert r.json()["code"] == "fragment_in_use"
    assert _count(session, Fragment) == 2


def test_unknown_fragment(client, client_user, expert):
    for path in ("", "/motion", "/bvh"):
        r = client.get(f"/api/v1/fragments/424242{path}", headers=client_user.headers)
        assert r.status_code == 404
        assert r.json() == {"code": "not_found", "detail": "fragment 424242 does not exist"}
    for path in ("/motion", "/bvh"):  # to an expert, as a fragment not handed to them
        r = client.get(f"/api/v1/fragments/424242{path}", headers=expert.headers)
        assert r.json() == {"code": "not_found", "detail": "fragment 424242 does not exist"}
