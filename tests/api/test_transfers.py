"""Transfers: submit (job) with target or keyframes, read, download; validation and roles."""

from __future__ import annotations

import pytest
import sqlalchemy as sa

from app.motion import bvh
from app.tables import Job, Take, Transfer
from tests.ml_data import assert_succeeded, count, prepare_small, run_jobs, seed_small

URL = "/api/v1/transfers"
TARGET = {"flow": 1.0, "weight": -2.0, "time": 0.5}
TRANSFER_KEYS = {"id", "take_id", "status", "target", "keyframes", "result_take_id", "job_id",
                 "report", "created_at"}


@pytest.fixture
def prepared(session, session_factory, test_settings):
    prepare_small(session, session_factory, test_settings)
    session.rollback()
    return session


def _take(session) -> int:
    return session.scalar(sa.select(Take.id).where(Take.source == "demo").order_by(Take.id))


def test_submit_read_download(client, client_user, admin, prepared, session_factory,
                              test_settings):
    from tests.dbfixtures import make_user

    take_id = _take(prepared)
    headers = {**client_user.headers, "Idempotency-Key": "tr-1"}
    r = client.post(URL, json={"take_id": take_id, "target": TARGET}, headers=headers)
    assert r.status_code == 202, r.text
    body = r.json()
    assert set(body) == {"transfer", "job"}
    transfer = body["transfer"]
    assert set(transfer) == TRANSFER_KEYS
    assert (transfer["take_id"], transfer["target"], transfer["status"]) == (take_id, TARGET,
                                                                              "queued")
    assert body["job"]["id"] == transfer["job_id"] and body["job"]["kind"] == "transfers.run"
    assert r.headers["Location"] == f"{URL}/{transfer['id']}"  # the transfer's id, not the job's
    again = client.post(URL, json={"take_id": take_id, "target": TARGET}, headers=headers)
    assert again.json()["transfer"]["id"] == transfer["id"]
    r = client.get(f"{URL}/{transfer['id']}/bvh", headers=client_user.headers)
    assert r.status_code == 409
    assert_succeeded(run_jobs(session_factory, test_settings, prepared))
    done = client.get(f"{URL}/{transfer['id']}", headers=client_user.headers).json()
    assert done["status"] == "succeeded" and done["report"]["snippets"]
    report = done["report"]
    assert {"unreachable_snippets", "reach_tolerance", "clip_to_reach"} <= set(report)
    assert report["clip_to_reach"] is False
    for n, s in enumerate(report["snippets"]):
        assert {"reachable_min", "reachable_max", "target_distance", "unreachable",
                "requested_target"} <= set(s)
        for f in ("flow", "weight", "time"):
            assert s["reachable_min"][f] <= s["predicted"][f] + 1e-9
            assert s["predicted"][f] <= s["reachable_max"][f] + 1e-9
        assert s["target_distance"] <= s["distance"] + 1e-9
        assert s["unreachable"] == (s["target_distance"] > report["reach_tolerance"])
        assert s["unreachable"] == (n in report["unreachable_snippets"])
    assert bool(report["unreachable_snippets"]) == any(
        "out of reach" in w for w in report["warnings"])
    r = client.get(f"{URL}/{transfer['id']}/bvh", headers=client_user.headers)
    assert r.status_code == 200
    assert bvh.parse(r.text).n_frames == done["report"]["output_frames"]
    assert client.get(URL, headers=client_user.headers).json()["total"] == 1
    assert client.get(f"{URL}?take_id={take_id}", headers=admin.headers).json()["total"] == 1
    # another client neither sees nor downloads it
    other = make_user(session_factory, "client2", "client")
    assert client.get(f"{URL}/{transfer['id']}", headers=other.headers).status_code == 404
    assert client.get(f"{URL}/{transfer['id']}/bvh", headers=other.headers).status_code == 404
    assert client.get(URL, headers=other.headers).json()["total"] == 0
    assert count(prepared, Transfer) == 1


def test_clip_to_reach(client, client_user, prepared, session_factory, test_settings):
    far = {"flow": 3.0, "weight": -3.0, "time": 3.0}
    r = client.post(URL, json={"take_id": _take(prepared), "target": far, "clip_to_reach": True},
                    headers=client_user.headers)
    assert r.status_code == 202, r.text
    jobs = run_jobs(session_factory, test_settings, prepared)
    assert_succeeded(jobs)
    done = client.get(f"{URL}/{r.json()['transfer']['id']}", headers=client_user.headers).json()
    report = done["report"]
    assert report["clip_to_reach"] is True and report["unreachable_snippets"]
    assert jobs[-1].result["unreachable_snippets"] == report["unreachable_snippets"]
    for s in report["snippets"]:
        assert s["requested_target"] == far
        for f in ("flow", "weight", "time"):
            lo, hi = s["reachable_min"][f], s["reachable_max"][f]
            assert s["target"][f] == pytest.approx(min(max(far[f], lo), hi))


def test_keyframes(client, client_user, prepared):
    keyframes = [{"time_s": 0.0, **TARGET}, {"time_s": 2.0, "flow": -1.0, "weight": 0.0,
                                             "time": 0.0}]
    r = client.post(URL, json={"take_id": _take(prepared), "keyframes": keyframes},
                    headers=client_user.headers)
    assert r.status_code == 202 and r.json()["transfer"]["keyframes"] == keyframes


@pytest.mark.parametrize(
    "body",
    [
        {"take_id": 1},
        {"take_id": 1, "target": TARGET, "keyframes": [{"time_s": 0, **TARGET}]},
        {"take_id": 1, "target": {"flow": 3.5, "weight": 0, "time": 0}},
        {"take_id": 1, "target": {"flow": 0, "weight": 0}},
        {"take_id": 1, "keyframes": []},
        {"take_id": 1, "keyframes": [{"time_s": 2, **TARGET}, {"time_s": 1, **TARGET}]},
        {"take_id": 0, "target": TARGET},
        {"take_id": "one", "target": TARGET},
    ],
)
def test_bad_bodies_are_422_and_write_nothing(client, client_user, session, body):
    r = client.post(URL, json=body, headers=client_user.headers)
    assert r.status_code == 422 and r.json()["code"] == "validation_error", r.text
    assert count(session, Transfer) == 0 and count(session, Job) == 0


def test_before_any_model_is_409_with_a_clear_message(client, client_user, session):
    seed_small(session, n_performers=1)
    r = client.post(URL, json={"take_id": _take(session), "target": TARGET},
                    headers=client_user.headers)
    assert r.status_code == 409
    assert r.json() == {
        "code": "conflict",
        "detail": "no style model has been trained yet; train one with POST /models/train",
    }
    assert count(session, Transfer) == 0 and count(session, Job) == 0


def test_unknown_take_and_roles(client, client_user, expert, prepared):
    r = client.post(URL, json={"take_id": 999999, "target": TARGET}, headers=client_user.headers)
    assert r.status_code == 404
    r = client.post(URL, json={"take_id": _take(prepared), "target": TARGET},
                    headers=expert.headers)
    assert r.status_code == 403
    assert client.get(URL, headers=expert.headers).status_code == 403
    assert client.get(f"{URL}/999999", headers=client_user.headers).status_code == 404
    assert count(prepared, Transfer) == 0


def test_preview_answers_the_motion_and_report_without_a_job(client, client_user, expert,
                                                             prepared):
    from app.services import previews

    previews.preview_cache().clear()
    jobs = count(prepared, Job)
    take_id = _take(prepared)
    body = {"take_id": take_id, "target": TARGET}
    r = client.post(f"{URL}/preview", json=body, headers=client_user.headers)
    assert r.status_code == 200, r.text
    out = r.json()
    assert out["take_id"] == take_id and out["target"] == TARGET
    assert out["segmentation_cached"] is False
    motion = client.get(f"/api/v1/takes/{take_id}/motion", headers=client_user.headers).json()
    assert set(out["motion"]) == set(motion)  # the viewer's format
    assert out["report"]["snippets"] and out["report"]["output_frames"] == out["motion"]["n_frames"]
    r = client.post(f"{URL}/preview", json=body, headers=client_user.headers)
    assert r.json()["segmentation_cached"] is True
    assert count(prepared, Transfer) == 0 and count(prepared, Job) == jobs
    assert client.post(f"{URL}/preview", json=body, headers=expert.headers).status_code == 403
    assert client.post(f"{URL}/preview", json={**body, "take_id": 999999},
                       headers=client_user.headers).status_code == 404
    bad = client.post(f"{URL}/preview", json={**body, "target": {**TARGET, "flow": 4}},
                      headers=client_user.headers)
    assert bad.status_code == 422
    previews.preview_cache().clear()


def test_preview_limit_is_the_setting_and_a_longer_take_is_422_naming_the_queued_transfer(
    client, client_user, prepared, session_factory, test_settings, monkeypatch
):
    from fastapi.testclient import TestClient

    from app.main import create_app
    from app.services import previews
    from app.settings import Settings

    body = {"take_id": _take(prepared), "target": TARGET}
    assert client.post(f"{URL}/preview", json=body, headers=client_user.headers).status_code == 200
    monkeypatch.setenv("MOTIONSTYLE_PREVIEW_MAX_SECONDS", "1")
    settings = Settings(database_url=test_settings.database_url, environment="test",
                        secret_key=test_settings.secret_key, var_dir=test_settings.var_dir,
                        in_process_worker=False, seed_demo=False)
    assert settings.preview_max_seconds == 1.0
    app = create_app(settings, session_factory=session_factory, bootstrap_admin=False)
    with TestClient(app, raise_server_exceptions=False) as short:
        r = short.post(f"{URL}/preview", json=body, headers=client_user.headers)
    previews.preview_cache().clear()
    assert r.status_code == 422
    assert r.json()["code"] == "invalid_input"
    assert "at most 1 s" in r.json()["detail"] and "POST /transfers" in r.json()["detail"]
    monkeypatch.setenv("MOTIONSTYLE_PREVIEW_MAX_SECONDS", "0")
    with pytest.raises(ValueError, match="preview_max_seconds"):
        Settings(environment="test", var_dir=test_settings.var_dir)
