"""Takes: upload, limits, parse errors, listing, BVH byte-for-byte, motion view."""

from __future__ import annotations

import numpy as np
import sqlalchemy as sa

from app.motion import bvh
from app.motion.kinematics import forward_kinematics
from app.tables import SkeletonRow, Take
from tests.factories import TakeFactory, tiny_bvh


def _count(session, model) -> int:
    session.rollback()
    return session.scalar(sa.select(sa.func.count()).select_from(model))


def _upload(client, who, data: bytes, filename="walk.bvh", **form):
    return client.post(
        "/api/v1/takes",
        files={"file": (filename, data, "text/plain")},
        data=form,
        headers=who.headers,
    )


def test_upload_take_stores_original_and_motion(client, admin, session):
    text = tiny_bvh(20, seed=3).replace("\n", "\r\n")  # CRLF must survive byte-for-byte
    data = text.encode()
    r = _upload(client, admin, data, performer="p1", description="first")
    assert r.status_code == 201, r.text
    body = r.json()
    assert set(body) == {
        "id", "name", "performer", "description", "fps", "n_frames", "skeleton_id",
        "source", "created_at",
    }
    assert body["name"] == "walk"
    assert (body["performer"], body["description"], body["source"]) == ("p1", "first", "upload")
    assert body["n_frames"] == 20
    assert abs(body["fps"] - 1 / 0.033333) < 1e-6
    take = session.get(Take, body["id"])
    assert take.original_bvh == data
    assert take.created_by_id == admin.id
    r = client.get(f"/api/v1/takes/{body['id']}/bvh", headers=admin.headers)
    assert r.status_code == 200
    assert r.content == data
    assert r.headers["content-type"].startswith("text/plain")
    assert "attachment" in r.headers["content-disposition"]


def test_client_role_may_upload_expert_may_not(client, client_user, expert, session):
    assert _upload(client, client_user, tiny_bvh().encode()).status_code == 201
    r = _upload(client, expert, tiny_bvh().encode())
    assert r.status_code == 403
    assert _count(session, Take) == 1


def test_same_skeleton_is_shared(client, admin, session):
    a = _upload(client, admin, tiny_bvh(seed=1).encode()).json()
    b = _upload(client, admin, tiny_bvh(seed=2).encode()).json()
    c = _upload(client, admin, tiny_bvh(joints=("Root", "A", "B")).encode()).json()
    assert a["skeleton_id"] == b["skeleton_id"] != c["skeleton_id"]
    assert _count(session, SkeletonRow) == 2
    r = client.get(f"/api/v1/takes?skeleton_id={a['skeleton_id']}", headers=admin.headers)
    assert r.json()["total"] == 2


def test_garbage_bvh_is_422_with_line_and_nothing_written(client, admin, session):
    bad = tiny_bvh().replace("CHANNELS 3 Zrotation", "CHANNELS 3 Wrotation", 1).encode()
    r = _upload(client, admin, bad)
    assert r.status_code == 422
    body = r.json()
    assert body["code"] == "invalid_motion"
    assert body["detail"].startswith("line ")
    for data in (b"\x00\xff\xfe garbage", b"", b"HIERARCHY\n"):
        r = _upload(client, admin, data)
        assert r.status_code == 422, data
        assert r.json()["code"] == "invalid_motion"
    assert _count(session, Take) == 0
    assert _count(session, SkeletonRow) == 0


def test_upload_size_cap_is_413(app, client, admin, session):
    limit = app.state.settings.max_upload_bytes
    text = tiny_bvh().encode()
    r = _upload(client, admin, text + b" " * (limit - len(text) + 1))
    assert r.status_code == 413
    assert r.json()["code"] == "payload_too_large"
    r = _upload(client, admin, b"x" * (limit + 200_000))  # refused by the body cap
    assert r.status_code == 413
    assert r.json()["code"] == "payload_too_large"
    assert _count(session, Take) == 0


def test_frame_cap(app, client, admin, session):
    app.state.settings.max_frames = 10
    r = _upload(client, admin, tiny_bvh(11).encode())
    assert r.status_code == 422
    assert r.json()["code"] == "invalid_motion"
    assert "10" in r.json()["detail"]
    assert _count(session, Take) == 0


def test_upload_bad_form(client, admin, session):
    r = client.post("/api/v1/takes", data={"name": "x"}, headers=admin.headers)
    assert r.status_code == 422
    assert r.json()["code"] == "validation_error"
    assert "file" in r.json()["detail"]
    r = client.post("/api/v1/takes", json={"file": "x"}, headers=admin.headers)
    assert r.status_code == 422
    assert _count(session, Take) == 0


def test_list_filters_and_pagination(client, admin, session):
    TakeFactory(performer="ann", name="Walk fast")
    TakeFactory(performer="bob", name="run", description="a brisk walk")
    TakeFactory(performer="ann", name="jump")
    r = client.get("/api/v1/takes", headers=admin.headers)
    assert r.status_code == 200
    assert r.json()["total"] == 3
    r = client.get("/api/v1/takes?performer=ann", headers=admin.headers)
    assert [t["name"] for t in r.json()["items"]] == ["Walk fast", "jump"]
    r = client.get("/api/v1/takes?q=WALK", headers=admin.headers)
    assert r.json()["total"] == 2
    r = client.get("/api/v1/takes?limit=1&offset=1", headers=admin.headers)
    assert r.json()["total"] == 3 and [t["name"] for t in r.json()["items"]] == ["run"]
    r = client.get("/api/v1/takes?source=nope", headers=admin.headers)
    assert r.status_code == 422


def test_unknown_take_is_404(client, admin):
    for path in ("", "/bvh", "/motion"):
        r = client.get(f"/api/v1/takes/999999{path}", headers=admin.headers)
        assert r.status_code == 404
        assert r.json() == {"code": "not_found", "detail": "take 999999 does not exist"}
    r = client.get("/api/v1/takes/abc", headers=admin.headers)
    assert r.status_code == 422
    r = client.get(f"/api/v1/takes/{2**40}", headers=admin.headers)
    assert r.status_code == 422


def test_motion_view_matches_forward_kinematics(client, admin):
    take = TakeFactory(frames=15)
    r = client.get(f"/api/v1/takes/{take.id}/motion", headers=admin.headers)
    assert r.status_code == 200
    view = r.json()
    assert (view["n_frames"], view["n_joints"]) == (15, 4)
    assert [j["name"] for j in view["joints"]] == ["Hips", "Spine", "Neck", "Head"]
    assert [j["parent"] for j in view["joints"]] == [-1, 0, 1, 2]
    motion = bvh.parse(take.original_bvh.decode())
    expected = forward_kinematics(motion)
    got = np.array(view["positions"]).reshape(15, 4, 3)
    np.testing.assert_allclose(got, expected, atol=1e-3)
    assert abs(view["fps"] - motion.fps) < 1e-9


def test_requires_auth(client):
    assert client.get("/api/v1/takes").status_code == 401
    assert client.post("/api/v1/takes").status_code == 401


def test_take_motion_frame_window(client, admin):
    take = TakeFactory(frames=15)
    full = client.get(f"/api/v1/takes/{take.id}/motion", headers=admin.headers).json()
    r = client.get(f"/api/v1/takes/{take.id}/motion?start=3&end=7", headers=admin.headers)
    assert r.status_code == 200 and r.json()["n_frames"] == 4
    assert r.json()["positions"] == full["positions"][3 * 12 : 7 * 12]
    r = client.get(f"/api/v1/takes/{take.id}/motion?start=20", headers=admin.headers)
    assert r.status_code == 422 and r.json()["code"] == "invalid_input"
    r = client.get(f"/api/v1/takes/{take.id}/motion?format=binary", headers=admin.headers)
    assert r.status_code == 422
