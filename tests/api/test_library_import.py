"""``POST /library/imports``: an admin's job under the library root; bad input is a 4xx."""

from __future__ import annotations

from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import func, select

from app.tables import Fragment, Job, LibraryFile, Take
from tests.factories import tiny_bvh

URL = "/api/v1/library/imports"
REGEX = r"(?P<performer>[a-z]+)_(?P<action>[a-z-]+)_\d+"


@pytest.fixture
def library_root(tmp_path) -> Path:
    root = tmp_path / "libraries"
    lab = root / "lab1"
    (lab / "s1").mkdir(parents=True)
    (lab / "ann_walk_01.bvh").write_text(tiny_bvh(12, seed=1), encoding="utf-8")
    (lab / "s1" / "bob_wave_02.bvh").write_text(tiny_bvh(14, seed=2), encoding="utf-8")
    (lab / "s1" / "broken.bvh").write_text("HIERARCHY\nROOT Hips\n{\n", encoding="utf-8")
    (root / "lab1.csv").write_text("file,action\nann_walk_01.bvh,stroll\n", encoding="utf-8")
    (tmp_path / "outside").mkdir()
    return root


@pytest.fixture
def test_settings(test_settings, library_root):
    return test_settings.model_copy(update={"library_root": library_root})


def _count(session, model) -> int:
    session.rollback()
    return session.scalar(select(func.count()).select_from(model))


def _run(client, admin, session_factory, settings, job_id) -> dict:
    from worker.loop import drain

    drain(session_factory, settings)
    r = client.get(f"/api/v1/jobs/{job_id}", headers=admin.headers)
    assert r.status_code == 200, r.text
    return r.json()


def test_an_admin_imports_a_directory_as_a_job(client, admin, session, session_factory,
                                                test_settings, library_root):
    r = client.post(URL, json={"directory": "lab1", "action_regex": REGEX},
                    headers=admin.headers)
    assert r.status_code == 202, r.text
    job = r.json()
    assert (job["kind"], job["status"]) == ("library.import", "queued")
    assert _count(session, Take) == 0  # nothing before the job runs
    job = _run(client, admin, session_factory, test_settings, job["id"])
    assert (job["status"], job["progress"]) == ("succeeded", 1.0), job
    assert job["message"] == "3 of 3 files"
    result = job["result"]
    lab = str((library_root / "lab1").resolve())
    assert {k: result[k] for k in ("directory", "found", "imported", "changed", "skipped",
                                   "failed", "actions", "unmatched", "unmatched_files")} == {
        "directory": lab, "found": 3, "imported": 2, "changed": 0, "skipped": 0, "failed": 1,
        "actions": {"walk": 1, "wave": 1}, "unmatched": 0, "unmatched_files": [],
    }
    assert [f["path"] for f in result["failures"]] == ["s1/broken.bvh"]
    assert len(result["skeletons"]) == 1 and result["skeletons"][0]["takes"] == 2
    session.rollback()
    takes = session.execute(select(Take.name, Take.performer, Take.created_by_id)
                            .order_by(Take.name)).all()
    assert [tuple(t) for t in takes] == [("ann_walk_01", "ann", admin.id),
                                         ("bob_wave_02", "bob", admin.id)]
    # a second job finds everything imported
    r = client.post(URL, json={"directory": str(library_root / "lab1"), "action_regex": REGEX},
                    headers=admin.headers)
    assert r.status_code == 202, r.text
    job = _run(client, admin, session_factory, test_settings, r.json()["id"])
    assert job["status"] == "succeeded", job
    assert (job["result"]["imported"], job["result"]["skipped"]) == (0, 2)
    assert _count(session, Take) == 2 == _count(session, LibraryFile)


def test_actions_from_a_csv_under_the_root(client, admin, session, session_factory,
                                           test_settings):
    r = client.post(URL, json={"directory": "lab1", "actions_csv": "lab1.csv"},
                    headers=admin.headers)
    assert r.status_code == 202, r.text
    job = _run(client, admin, session_factory, test_settings, r.json()["id"])
    assert job["status"] == "succeeded", job
    assert job["result"]["actions"] == {"stroll": 1}
    assert job["result"]["unmatched_files"] == ["s1/bob_wave_02.bvh"]
    session.rollback()
    assert session.scalars(select(Fragment.action)).all() == ["stroll"]


@pytest.mark.parametrize(("body", "status", "code", "words"), [
    ({"directory": "../outside"}, 422, "outside_library_root", "outside the library root"),
    ({"directory": "/tmp"}, 422, "outside_library_root", "outside the library root"),
    ({"directory": "lab2"}, 422, "not_found_under_library_root", "does not exist"),
    ({"directory": "lab1.csv"}, 422, "not_a_directory", "is not a directory"),
    ({"directory": "lab1", "action_regex": "([a-z]+)_"}, 422, "bad_action_regex",
     "no named group 'action'"),
    ({"directory": "lab1", "action_regex": "(?P<action>"}, 422, "bad_action_regex",
     "not a regular expression"),
    ({"directory": "lab1", "actions_csv": "../outside/x.csv"}, 422, "outside_library_root",
     "actions CSV"),
    ({"directory": "lab1", "action_regex": REGEX, "actions_csv": "lab1.csv"}, 422,
     "invalid_input", "not both"),
])
def test_bad_requests_answer_4xx_and_queue_nothing(client, admin, session, body, status, code,
                                                   words):
    r = client.post(URL, json=body, headers=admin.headers)
    assert (r.status_code, r.json()["code"]) == (status, code), r.text
    assert words in r.json()["detail"]
    assert _count(session, Job) == 0


def test_a_missing_directory_field_is_a_422(client, admin, session):
    r = client.post(URL, json={"action_regex": REGEX}, headers=admin.headers)
    assert r.status_code == 422
    assert "directory" in r.text
    assert _count(session, Job) == 0


def test_without_a_library_root_the_route_says_so(session, session_factory, test_settings,
                                                  admin):
    from app.main import create_app

    app = create_app(test_settings.model_copy(update={"library_root": None}),
                     session_factory=session_factory, bootstrap_admin=False)
    with TestClient(app, raise_server_exceptions=False) as c:
        r = c.post(URL, json={"directory": "lab1"}, headers=admin.headers)
    assert (r.status_code, r.json()["code"]) == (409, "library_root_unset")
    assert "MOTIONSTYLE_LIBRARY_ROOT" in r.json()["detail"]
    assert _count(session, Job) == 0


def test_only_admins_import(client, expert, client_user, session):
    for who in (expert, client_user):
        r = client.post(URL, json={"directory": "lab1"}, headers=who.headers)
        assert r.status_code == 403, r.text
    assert client.post(URL, json={"directory": "lab1"}).status_code == 401
    assert _count(session, Job) == 0
