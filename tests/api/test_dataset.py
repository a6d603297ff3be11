"""Dataset export / import through the API: zip round trip, bad uploads, roles."""

from __future__ import annotations

import io
import zipfile

import pytest

from app.tables import Blend, Fragment, Job, Label, Take
from app.tables.jobs import JobUpload
from tests.dbfixtures import empty_all_tables, make_user
from tests.ml_data import count, prepare_small


@pytest.fixture
def prepared(session, session_factory, test_settings):
    prepare_small(session, session_factory, test_settings, blends=6)
    session.rollback()
    return session


def _export(client, admin, session_factory, test_settings) -> bytes:
    """POST /dataset/export (a job), run it, download the zip."""
    from worker.loop import drain

    r = client.post("/api/v1/dataset/export", headers=admin.headers)
    assert r.status_code == 202, r.text
    job = r.json()
    assert (job["kind"], job["status"]) == ("datasets.export", "queued")
    r = client.get(f"/api/v1/dataset/export/{job['id']}", headers=admin.headers)
    assert (r.status_code, r.json()["code"]) == (409, "export_not_ready")
    drain(session_factory, test_settings)
    job = client.get(f"/api/v1/jobs/{job['id']}", headers=admin.headers).json()
    assert job["status"] == "succeeded", job
    r = client.get(f"/api/v1/dataset/export/{job['id']}", headers=admin.headers)
    assert r.status_code == 200 and r.headers["content-type"] == "application/zip"
    assert job["result"]["bytes"] == len(r.content)
    return r


def test_export_then_import_into_an_empty_database(client, admin, prepared, engine,
                                                   session_factory, test_settings):
    r = _export(client, admin, session_factory, test_settings)
    assert "attachment" in r.headers["content-disposition"]
    data = r.content
    with zipfile.ZipFile(io.BytesIO(data)) as zf:
        assert {"blends.csv", "labels.csv"} <= set(zf.namelist())
    prepared.close()
    empty_all_tables(engine)
    root = make_user(session_factory, "root2", "admin")
    r = client.post("/api/v1/dataset/import", files={"file": ("d.zip", data, "application/zip")},
                    headers=root.headers)
    assert r.status_code == 202, r.text
    job = r.json()
    assert (job["kind"], job["status"]) == ("datasets.import", "queued")
    assert count(prepared, Fragment) == 0  # nothing before the job runs
    _drain(session_factory, test_settings)
    job = client.get(f"/api/v1/jobs/{job['id']}", headers=root.headers).json()
    assert (job["status"], job["progress"]) == ("succeeded", 1.0), job
    assert job["result"] == {"fragments": 20, "blends": 6, "labels": 26}
    assert count(prepared, Fragment) == 20 and count(prepared, Blend) == 6
    assert count(prepared, Label) == 26
    assert count(prepared, JobUpload) == 0  # the upload is dropped once imported


def _drain(session_factory, test_settings) -> None:
    from worker.loop import drain

    drain(session_factory, test_settings)


def test_a_repeated_import_request_returns_the_same_job(client, admin, session):
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        zf.writestr("labels.csv", "item_id,flow,weight,time,annotator\n")
    headers = {**admin.headers, "Idempotency-Key": "import-1"}
    files = {"file": ("d.zip", buf.getvalue(), "application/zip")}
    first = client.post("/api/v1/dataset/import", files=files, headers=headers)
    again = client.post("/api/v1/dataset/import", files=files, headers=headers)
    assert first.status_code == again.status_code == 202
    assert first.json()["id"] == again.json()["id"]
    assert count(session, Job) == 1 and count(session, JobUpload) == 1


def test_a_malformed_dataset_fails_its_job_and_writes_nothing(
    client, admin, session, session_factory, test_settings
):
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        zf.writestr("blends.csv", "blend_id,fragment_i,fragment_j,alpha\nb1,f1,f2,0.5\n")
        zf.writestr("labels.csv", "item_id,flow,weight,time,annotator\n")
    r = client.post("/api/v1/dataset/import",
                    files={"file": ("d.zip", buf.getvalue(), "application/zip")},
                    headers=admin.headers)
    assert r.status_code == 202, r.text
    _drain(session_factory, test_settings)
    job = client.get(f"/api/v1/jobs/{r.json()['id']}", headers=admin.headers).json()
    assert (job["status"], job["error_type"], job["attempts"]) == ("failed", "InvalidInput", 1)
    assert job["error"].startswith("dataset: ")
    assert count(session, Take) == 0 and count(session, Fragment) == 0


@pytest.mark.parametrize(
    ("content", "status"),
    [
        (b"this is not a zip", 422),
        (b"", 422),
    ],
)
def test_bad_uploads_write_nothing(client, admin, session, content, status):
    r = client.post("/api/v1/dataset/import",
                    files={"file": ("d.zip", content, "application/zip")}, headers=admin.headers)
    assert r.status_code == status and r.json()["code"] == "invalid_input", r.text
    assert count(session, Take) == 0 and count(session, Job) == 0


def test_too_large_upload_is_413(client, admin, session, app):
    app.state.settings = app.state.settings.model_copy(update={"max_upload_bytes": 100})
    r = client.post("/api/v1/dataset/import",
                    files={"file": ("d.zip", b"x" * 1000, "application/zip")},
                    headers=admin.headers)
    assert r.status_code == 413 and r.json()["code"] == "payload_too_large"
    assert count(session, Take) == 0 and count(session, Job) == 0


def test_export_download_of_an_unknown_or_other_job_is_404(client, admin, session):
    from app.services.jobs import enqueue_job

    r = client.get("/api/v1/dataset/export/999999", headers=admin.headers)
    assert r.status_code == 404
    other = enqueue_job(session, "jobs.noop", {})
    session.commit()
    r = client.get(f"/api/v1/dataset/export/{other.id}", headers=admin.headers)
    assert r.status_code == 404 and "not a dataset export" in r.json()["detail"]


def test_roles(client, expert, client_user):
    assert client.post("/api/v1/dataset/export", headers=expert.headers).status_code == 403
    assert client.get("/api/v1/dataset/export/1", headers=client_user.headers).status_code == 403
    r = client.post("/api/v1/dataset/import", files={"file": ("d.zip", b"x", "application/zip")},
                    headers=client_user.headers)
    assert r.status_code == 403
    assert client.post("/api/v1/dataset/export").status_code == 401
