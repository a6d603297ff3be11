"""Evaluations: run (job), list, read the Table 1 report, the chart; validation and roles."""

from __future__ import annotations

import pytest

from app.tables import Evaluation, Job
from tests.ml_data import assert_succeeded, count, prepare_small, run_jobs

URL = "/api/v1/evaluations"


@pytest.fixture
def prepared(session, session_factory, test_settings):
    prepare_small(session, session_factory, test_settings)
    session.rollback()
    return session


def test_run_and_read(client, admin, client_user, expert, prepared, session_factory, test_settings):
    r = client.post(URL, json={"splits": 2, "test_size": 5, "seed": 3}, headers=admin.headers)
    assert r.status_code == 202 and r.json()["kind"] == "evaluations.run"
    assert client.get(URL, headers=expert.headers).status_code == 403
    listed = client.get(URL, headers=client_user.headers).json()
    assert listed["total"] == 1 and listed["items"][0]["status"] == "queued"
    ev_id = listed["items"][0]["id"]
    r = client.get(f"{URL}/{ev_id}/chart.png", headers=client_user.headers)
    assert r.status_code == 409 and "no chart yet" in r.json()["detail"]
    assert_succeeded(run_jobs(session_factory, test_settings, prepared))
    body = client.get(f"{URL}/{ev_id}", headers=client_user.headers).json()
    assert set(body) == {"id", "status", "settings", "report", "markdown", "job_id",
                         "created_at"}
    assert body["status"] == "succeeded"
    assert body["settings"]["splits"] == 2 and body["settings"]["test_size"] == 5
    methods = body["report"]["methods"]
    assert set(methods) == {"linear", "ridge", "krr", "svr"}
    assert set(methods["krr"]["flow"]) == {"mse_mean", "mse_std"}
    assert body["markdown"].startswith("| Function approximation method |")
    chart = client.get(f"{URL}/{ev_id}/chart.png", headers=client_user.headers)
    assert chart.status_code == 200 and chart.content.startswith(b"\x89PNG")
    assert client.get(f"{URL}/999999", headers=client_user.headers).status_code == 404


@pytest.mark.parametrize(
    ("body", "status"),
    [
        ({"splits": 0}, 422),
        ({"splits": 10_000}, 422),
        ({"test_size": 0}, 422),
        ({"splits": "all"}, 422),
        ({"splits": 2, "test_size": 5}, 409),  # nothing labelled yet
    ],
)
def test_bad_requests_write_nothing(client, admin, session, body, status):
    r = client.post(URL, json=body, headers=admin.headers)
    assert r.status_code == status, r.text
    assert count(session, Evaluation) == 0 and count(session, Job) == 0


def test_roles(client, expert, client_user, session):
    assert client.post(URL, json={}, headers=expert.headers).status_code == 403
    assert client.post(URL, json={}, headers=client_user.headers).status_code == 403
    assert client.get(URL).status_code == 401
    r = client.post(URL, json={}, headers={"Authorization": "Bearer wrong"})
    assert r.status_code == 401


def test_test_size_too_large_for_the_labels(client, admin, prepared):
    r = client.post(URL, json={"splits": 2, "test_size": 500}, headers=admin.headers)
    assert r.status_code == 409 and "test_size 500" in r.json()["detail"]
    assert count(prepared, Evaluation) == 0
