"""Project settings and anchors."""

from __future__ import annotations

import sqlalchemy as sa

from app.tables import Anchor, ProjectSettings
from tests.factories import BlendFactory, FragmentFactory

DEFAULTS = {"show_estimates": False, "show_anchors": True, "labels_per_item": 2,
            "repeat_share": 0.1}


def test_get_defaults_and_partial_update(client, admin, expert, session):
    r = client.get("/api/v1/project", headers=expert.headers)
    assert r.status_code == 200 and r.json() == DEFAULTS
    r = client.put("/api/v1/project", json={"labels_per_item": 3}, headers=admin.headers)
    assert r.status_code == 200 and r.json() == {**DEFAULTS, "labels_per_item": 3}
    session.rollback()
    assert session.get(ProjectSettings, 1).labels_per_item == 3


def test_bad_project_updates(client, admin, expert, session):
    for body in ({"repeat_share": 1.5}, {"labels_per_item": 0}, {"show_anchors": "maybe"},
                 {"unknown": 1}):
        r = client.put("/api/v1/project", json=body, headers=admin.headers)
        assert r.status_code == 422, body
        assert r.json()["code"] == "validation_error"
    r = client.put("/api/v1/project", json={"labels_per_item": 5}, headers=expert.headers)
    assert r.status_code == 403
    assert client.get("/api/v1/project", headers=admin.headers).json() == DEFAULTS


def test_set_and_list_anchors(client, admin, expert, session):
    frag, blend = FragmentFactory(), BlendFactory()
    r = client.put(
        "/api/v1/anchors",
        json={"factor": "flow", "pole": "bound", "item_type": "fragment", "item_id": frag.id},
        headers=admin.headers,
    )
    assert r.status_code == 200
    assert r.json() == {"factor": "flow", "pole": "bound", "item_type": "fragment",
                        "item_id": frag.id, "motion_url": f"/api/v1/fragments/{frag.id}/motion"}
    r = client.put(  # replacing the anchor of the same pole
        "/api/v1/anchors",
        json={"factor": "flow", "pole": "bound", "item_type": "blend", "item_id": blend.id},
        headers=admin.headers,
    )
    assert r.json()["item_type"] == "blend"
    r = client.get("/api/v1/anchors", headers=expert.headers)
    assert r.json() == {"items": [{"factor": "flow", "pole": "bound", "item_type": "blend",
                                   "item_id": blend.id,
                                   "motion_url": f"/api/v1/blends/{blend.id}/motion"}]}
    client.put("/api/v1/project", json={"show_anchors": False}, headers=admin.headers)
    assert client.get("/api/v1/anchors", headers=expert.headers).json() == {"items": []}
    assert len(client.get("/api/v1/anchors", headers=admin.headers).json()["items"]) == 1


def test_bad_anchors_write_nothing(client, admin, expert, session):
    frag = FragmentFactory()
    cases = [
        ({"factor": "flow", "pole": "strong", "item_type": "fragment", "item_id": frag.id}, 422),
        ({"factor": "space", "pole": "bound", "item_type": "fragment", "item_id": frag.id}, 422),
        ({"factor": "flow", "pole": "free", "item_type": "fragment", "item_id": 99999}, 404),
        ({"factor": "flow", "pole": "free", "item_type": "take", "item_id": frag.id}, 422),
    ]
    for body, code in cases:
        r = client.put("/api/v1/anchors", json=body, headers=admin.headers)
        assert r.status_code == code, body
    body = {"factor": "flow", "pole": "free", "item_type": "fragment", "item_id": frag.id}
    assert client.put("/api/v1/anchors", json=body, headers=expert.headers).status_code == 403
    session.rollback()
    assert session.scalar(sa.select(sa.func.count()).select_from(Anchor)) == 0
