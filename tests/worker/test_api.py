"""GET /jobs, GET /jobs/{id}, POST /jobs/{id}/cancel and GET /workers."""

from __future__ import annotations

from datetime import timedelta

import sqlalchemy as sa

from app.tables.base import utcnow
from app.tables.jobs import Job, WorkerHeartbeat
from worker.loop import Worker, drain

API = "/api/v1"


def test_failed_job_is_shown_with_its_message(
    client, admin, session_factory, wsettings, registry, enqueue
):
    job_id = enqueue("test.fail", {"message": "bad things"}, max_attempts=2, created_by_id=admin.id)
    drain(session_factory, wsettings, tasks=registry)

    res = client.get(f"{API}/jobs/{job_id}", headers=admin.headers)
    assert res.status_code == 200
    body = res.json()
    assert {k: body[k] for k in ("id", "kind", "status", "attempts", "max_attempts")} == {
        "id": job_id,
        "kind": "test.fail",
        "status": "failed",
        "attempts": 2,
        "max_attempts": 2,
    }
    assert (body["error_type"], body["error"], body["result"]) == (
        "RuntimeError",
        "bad things",
        None,
    )
    assert body["finished_at"] is not None and body["parent_id"] is None
    assert set(body) == {
        "id", "kind", "status", "priority", "progress", "message", "attempts", "max_attempts",
        "error_type", "error", "result", "parent_id", "created_at", "started_at", "finished_at",
    }  # fmt: skip


def test_users_see_only_their_own_jobs(client, admin, expert, client_user, enqueue,
                                       session_factory):
    from tests.dbfixtures import make_user

    other = make_user(session_factory, "client2", "client")
    mine = enqueue("test.record", created_by_id=client_user.id)
    theirs = enqueue("test.record", created_by_id=other.id)

    res = client.get(f"{API}/jobs", headers=client_user.headers)
    assert res.status_code == 200
    assert [j["id"] for j in res.json()["items"]] == [mine] and res.json()["total"] == 1
    assert res.json()["total_exact"] is True

    res = client.get(f"{API}/jobs?status=queued&kind=test.record", headers=admin.headers)
    assert [j["id"] for j in res.json()["items"]] == [theirs, mine]

    # another user's job answers as if it did not exist; experts start no jobs and see none
    res = client.get(f"{API}/jobs/{theirs}", headers=client_user.headers)
    assert res.status_code == 404 and res.json()["code"] == "not_found"
    res = client.post(f"{API}/jobs/{theirs}/cancel", headers=client_user.headers)
    assert res.status_code == 404
    assert client.get(f"{API}/jobs/{theirs}", headers=other.headers).status_code == 200
    for method, url in (("GET", f"{API}/jobs"), ("GET", f"{API}/jobs/{mine}"),
                        ("POST", f"{API}/jobs/{mine}/cancel")):
        assert client.request(method, url, headers=expert.headers).status_code == 403
    assert client.get(f"{API}/jobs/999999", headers=admin.headers).json()["code"] == "not_found"
    assert client.get(f"{API}/jobs?status=bogus", headers=admin.headers).status_code == 422
    assert client.get(f"{API}/jobs").status_code == 401


def test_cancel_through_the_api(client, client_user, session_factory, enqueue):
    job_id = enqueue("test.record", created_by_id=client_user.id)
    res = client.post(f"{API}/jobs/{job_id}/cancel", headers=client_user.headers)
    assert res.status_code == 200
    assert res.json()["status"] == "cancelled"
    res = client.post(f"{API}/jobs/{job_id}/cancel", headers=client_user.headers)
    assert res.status_code == 409 and res.json()["code"] == "conflict"
    with session_factory() as s:
        assert s.get(Job, job_id).status == "cancelled"


def test_workers_endpoint_shows_alive_and_stopped_workers(
    client, admin, expert, session_factory, wsettings, registry, marks
):
    app_settings = client.app.state.settings
    stale = utcnow() - timedelta(seconds=10 * app_settings.heartbeat_interval_s)
    with session_factory() as s:
        ghost = WorkerHeartbeat(worker_id="ghost", hostname="h", pid=1, state="busy")
        ghost.last_seen_at = ghost.started_at = stale
        s.add(ghost)
        s.commit()
    worker = Worker(session_factory, wsettings, tasks=registry, worker_id="live")
    worker.start()
    try:
        res = client.get(f"{API}/workers", headers=admin.headers)
        assert res.status_code == 200
        by_id = {w["worker_id"]: w for w in res.json()["items"]}
        assert res.json()["total"] == 2
        assert by_id["live"]["alive"] is True and by_id["live"]["state"] == "idle"
        assert by_id["ghost"]["alive"] is False
        assert client.get(f"{API}/workers", headers=expert.headers).status_code == 403
    finally:
        worker.close()
    res = client.get(f"{API}/workers", headers=admin.headers)
    live = next(w for w in res.json()["items"] if w["worker_id"] == "live")
    assert (live["state"], live["alive"]) == ("stopped", False)
    with session_factory() as s:
        assert s.scalar(sa.select(sa.func.count()).select_from(WorkerHeartbeat)) == 2
