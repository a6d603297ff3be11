"""Blend generation and blends: validation (alpha range, skeletons, ids), roles, reads."""

from __future__ import annotations

import pytest
import sqlalchemy as sa

from app.motion import bvh
from app.services import matching
from app.tables import Fragment, Job
from tests.factories import FragmentFactory
from tests.ml_data import assert_succeeded, count, run_jobs, seed_small

URL = "/api/v1/blends/generate"


@pytest.fixture
def matched(session, session_factory, test_settings):
    seed_small(session, n_performers=2)
    matching.enqueue_matching(session, n_clusters=5)
    assert_succeeded(run_jobs(session_factory, test_settings, session))
    return session


def test_generate_list_read(client, admin, expert, matched, session_factory, test_settings):
    r = client.post(URL, json={"count": 4, "alpha_min": 0.0, "alpha_max": 1.0, "seed": 2},
                    headers=admin.headers)
    assert r.status_code == 202, r.text
    assert r.json()["kind"] == "blends.generate"
    assert_succeeded(run_jobs(session_factory, test_settings, matched))
    listed = client.get("/api/v1/blends", headers=admin.headers).json()
    assert listed["total"] == 4
    blend = listed["items"][0]
    assert set(blend) == {"id", "fragment_i", "fragment_j", "alpha", "n_frames", "method",
                          "quality", "flagged", "created_at", "estimate"}
    assert all(set(b["estimate"]) == {"flow", "weight", "time"} for b in listed["items"])
    assert 0.0 <= blend["alpha"] <= 1.0 and blend["method"] == "space_time"
    one = client.get(f"/api/v1/blends/{blend['id']}", headers=admin.headers).json()
    assert one == blend
    by_fragment = client.get(f"/api/v1/blends?fragment_id={blend['fragment_i']}",
                             headers=admin.headers).json()
    assert all(blend["fragment_i"] in (b["fragment_i"], b["fragment_j"])
               for b in by_fragment["items"]) and by_fragment["total"] >= 1
    flagged = client.get("/api/v1/blends?flagged=true", headers=admin.headers).json()
    assert all(b["flagged"] for b in flagged["items"])
    # experts view a blend's motion only once the queue hands it to them (tests/api/
    # test_access.py), never its metadata
    assert client.get("/api/v1/blends", headers=expert.headers).status_code == 403
    assert client.get(f"/api/v1/blends/{blend['id']}", headers=expert.headers).status_code == 403
    assert client.get(f"/api/v1/blends/{blend['id']}/motion",
                      headers=expert.headers).status_code == 404
    view = client.get(f"/api/v1/blends/{blend['id']}/motion", headers=admin.headers)
    assert view.status_code == 200
    body = view.json()
    assert body["n_frames"] == blend["n_frames"] and body["n_joints"] == 19
    assert len(body["positions"]) == body["n_frames"] * 19 * 3
    text = client.get(f"/api/v1/blends/{blend['id']}/bvh", headers=admin.headers)
    assert text.status_code == 200 and bvh.parse(text.text).n_frames == blend["n_frames"]
    assert client.get("/api/v1/blends/999999", headers=admin.headers).status_code == 404
    assert client.get("/api/v1/blends/999999/motion", headers=admin.headers).status_code == 404


@pytest.mark.parametrize(
    "body",
    [
        {"count": 3, "alpha_min": -0.3},
        {"count": 3, "alpha_max": 1.3},
        {"count": 3, "alpha_min": 0.9, "alpha_max": 0.1},
        {"count": 0},
        {"count": "many"},
        {"count": 3, "fragment_i": 1},
        {"count": 3, "seed": -1},
    ],
)
def test_bad_bodies_are_422_and_write_nothing(client, admin, matched, body):
    r = client.post(URL, json=body, headers=admin.headers)
    assert r.status_code == 422 and r.json()["code"] == "validation_error", r.text
    assert count(matched, Job) == 1  # the matching job only


def test_skeleton_mismatch_unknown_ids_and_roles(client, admin, expert, matched):
    demo = matched.scalar(sa.select(Fragment.id).order_by(Fragment.id))
    other = FragmentFactory()  # a take on another skeleton
    r = client.post(URL, json={"count": 2, "fragment_i": demo, "fragment_j": other.id},
                    headers=admin.headers)
    assert r.status_code == 409 and "different skeletons" in r.json()["detail"]
    r = client.post(URL, json={"count": 2, "fragment_i": demo, "fragment_j": 999999},
                    headers=admin.headers)
    assert r.status_code == 404 and r.json()["code"] == "not_found"
    assert client.post(URL, json={"count": 2}, headers=expert.headers).status_code == 403
    assert client.post(URL, json={"count": 2}).status_code == 401
    assert count(matched, Job) == 1


def test_before_matching_is_409(client, admin, session):
    seed_small(session, n_performers=1)
    r = client.post(URL, json={"count": 2}, headers=admin.headers)
    assert r.status_code == 409 and "run content matching first" in r.json()["detail"]
    assert count(session, Job) == 0
