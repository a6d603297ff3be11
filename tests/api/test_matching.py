"""POST /matching and GET /clusters: roles, validation, idempotency, nothing written on 4xx."""

from __future__ import annotations

import pytest

from app.tables import Job
from tests.ml_data import assert_succeeded, count, run_jobs, seed_small

URL = "/api/v1/matching"


def test_matching_job_and_clusters(client, admin, client_user, expert, session, session_factory,
                                   test_settings):
    seed_small(session)
    r = client.post(URL, json={"n_clusters": 5}, headers=admin.headers)
    assert r.status_code == 202, r.text
    job = r.json()
    assert (job["kind"], job["status"], job["progress"]) == ("matching.run", "queued", 0.0)
    assert set(job) >= {"id", "attempts", "max_attempts", "error", "result", "parent_id"}
    assert_succeeded(run_jobs(session_factory, test_settings))
    assert client.get("/api/v1/clusters", headers=expert.headers).status_code == 403
    r = client.get("/api/v1/clusters", headers=client_user.headers)
    assert r.status_code == 200
    body = r.json()
    assert body["total"] == 5
    for c in body["items"]:
        assert set(c) == {"cluster", "fragment_ids", "medoid_id", "actions"}
        assert len(c["fragment_ids"]) == 4 and len(c["actions"]) == 1
    assert client.get("/api/v1/clusters?limit=2", headers=client_user.headers).json()["total"] == 5
    page = client.get("/api/v1/clusters?limit=2", headers=client_user.headers).json()
    assert len(page["items"]) == 2


def test_idempotency_key(client, admin, session):
    seed_small(session, n_performers=1)
    a = client.post(URL, json={}, headers={**admin.headers, "Idempotency-Key": "m-1"})
    b = client.post(URL, json={}, headers={**admin.headers, "Idempotency-Key": "m-1"})
    c = client.post(URL, json={}, headers={**admin.headers, "Idempotency-Key": "m-2"})
    assert a.status_code == b.status_code == c.status_code == 202
    assert a.json()["id"] == b.json()["id"] != c.json()["id"]
    assert count(session, Job) == 2
    long_key = client.post(URL, json={}, headers={**admin.headers, "Idempotency-Key": "k" * 91})
    assert long_key.status_code == 422


@pytest.mark.parametrize(
    ("body", "status", "code"),
    [
        ({"n_clusters": 0}, 422, "validation_error"),
        ({"n_clusters": "five"}, 422, "validation_error"),
        ({"clusters": 3}, 422, "validation_error"),
    ],
)
def test_bad_bodies_write_nothing(client, admin, session, body, status, code):
    seed_small(session, n_performers=1)
    r = client.post(URL, json=body, headers=admin.headers)
    assert r.status_code == status and r.json()["code"] == code
    assert count(session, Job) == 0


def test_roles_and_empty_database(client, admin, expert, client_user, session):
    r = client.post(URL, json={}, headers=expert.headers)
    assert r.status_code == 403 and r.json()["code"] == "forbidden"
    assert client.post(URL, json={}, headers=client_user.headers).status_code == 403
    r = client.post(URL, json={})
    assert r.status_code == 401 and r.json()["code"] == "unauthorized"
    r = client.post(URL, json={}, headers=admin.headers)
    assert r.status_code == 409 and "at least 2 fragments" in r.json()["detail"]
    assert client.get("/api/v1/clusters").status_code == 401
    assert count(session, Job) == 0
