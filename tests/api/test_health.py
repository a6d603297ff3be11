"""Health, readiness, request ids, error shape, static front end."""

from __future__ import annotations


def test_healthz(client):
    r = client.get("/healthz")
    assert r.status_code == 200
    assert r.json() == {"status": "ok"}


def test_readyz(client):
    r = client.get("/readyz")
    assert r.status_code == 200
    assert r.json() == {"status": "ready", "database": "ok"}


def test_request_id_is_generated_and_echoed(client):
    r = client.get("/healthz")
    assert len(r.headers["x-request-id"]) == 32
    r = client.get("/healthz", headers={"X-Request-ID": "abc-123"})
    assert r.headers["x-request-id"] == "abc-123"


def test_unknown_api_path_is_json_404(client):
    r = client.get("/api/v1/no-such-thing")
    assert r.status_code == 404
    assert r.json()["code"] == "not_found"


def test_openapi_is_served_under_api_v1(client):
    r = client.get("/api/v1/openapi.json")
    assert r.status_code == 200
    paths = r.json()["paths"]
    assert "/api/v1/takes" in paths
    assert "/api/v1/labels/next" in paths


def test_access_log_line(client, caplog):
    with caplog.at_level("INFO", logger="motionstyle.access"):
        client.get("/healthz", headers={"X-Request-ID": "req42"})
    lines = [r.getMessage() for r in caplog.records if r.name == "motionstyle.access"]
    assert any("request_id=req42" in line and "status=200" in line for line in lines)


def test_readyz_503_when_database_unreachable(test_settings):
    from fastapi.testclient import TestClient

    from app.db import build_engine, build_session_factory
    from app.main import create_app

    engine = build_engine("postgresql+psycopg://nobody@127.0.0.1:1/none?connect_timeout=1")
    app = create_app(
        test_settings, session_factory=build_session_factory(engine), bootstrap_admin=False
    )
    with TestClient(app, raise_server_exceptions=False) as c:
        r = c.get("/readyz")
    engine.dispose()
    assert r.status_code == 503
    assert r.json() == {"status": "unavailable", "database": "unreachable"}
