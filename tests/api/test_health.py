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


def _embedded_settings(tmp_path, **overrides):
    from app.settings import Settings

    values = {"var_dir": tmp_path / "var", "environment": "test", "in_process_worker": False,
              "seed_demo": False, "port": 8123}
    return Settings(**{**values, **overrides})


def test_embedded_start_migrates_and_prints_first_admin_link(tmp_path, caplog):
    import re

    from fastapi.testclient import TestClient

    from app.main import create_app

    settings = _embedded_settings(tmp_path)
    with caplog.at_level("WARNING", logger="app.main"):
        with TestClient(create_app(settings)) as c:
            messages = " ".join(r.getMessage() for r in caplog.records)
            match = re.search(r"http://127\.0\.0\.1:8123/#login=(\S+)", messages)
            assert match, messages
            code = match.group(1)
            assert "API token:" not in messages  # the log carries a one-time code only
            r = c.post("/api/v1/auth/login", json={"code": code})
            assert r.status_code == 200 and r.json()["role"] == "admin"
            assert c.get("/api/v1/auth/me").json()["name"] == "admin"
            c.cookies.clear()
            assert c.post("/api/v1/auth/login", json={"code": code}).status_code == 401
    assert (tmp_path / "var" / "motionstyle.db").is_file()
    caplog.clear()
    with caplog.at_level("WARNING", logger="app.main"):
        with TestClient(create_app(settings)):
            pass  # a second start creates no second admin and prints no token
    assert "login" not in " ".join(r.getMessage() for r in caplog.records)


def test_demo_seed_failure_does_not_stop_the_app(tmp_path, monkeypatch, caplog):
    from fastapi.testclient import TestClient

    import app.services.demo as demo
    from app.main import create_app

    def broken(_factory, _settings):
        raise RuntimeError("demo generator exploded")

    monkeypatch.setattr(demo, "seed_demo_if_empty", broken)
    with caplog.at_level("ERROR", logger="app.main"):
        with TestClient(create_app(_embedded_settings(tmp_path, seed_demo=True))) as c:
            assert c.get("/healthz").status_code == 200
    assert any("demo corpus failed" in r.getMessage() for r in caplog.records)


def test_in_process_worker_started_and_stopped(tmp_path, monkeypatch):
    from fastapi.testclient import TestClient

    import worker.inprocess as inprocess
    from app.main import create_app

    events = []

    class FakeWorker:
        def stop(self):
            events.append("stop")

    def fake_start(factory, settings):
        events.append("start")
        return FakeWorker()

    monkeypatch.setattr(inprocess, "start_in_process_worker", fake_start)
    with TestClient(create_app(_embedded_settings(tmp_path, in_process_worker=True))):
        assert events == ["start"]
    assert events == ["start", "stop"]


def test_unexpected_error_is_generic_500(app, caplog):
    from fastapi.testclient import TestClient

    def boom():
        raise RuntimeError("secret internals")

    app.add_api_route("/boom", boom)
    app.router.routes.insert(0, app.router.routes.pop())  # ahead of the static mount

    with caplog.at_level("ERROR", logger="app.api.errors"):
        with TestClient(app, raise_server_exceptions=False) as c:
            r = c.get("/boom")
    assert r.status_code == 500
    assert r.json() == {"code": "internal_error", "detail": "internal server error"}
    assert "secret" not in r.text
    assert any(r.exc_info for r in caplog.records)


def test_frontend_and_three_are_served_without_shadowing_api(client, app):
    frontend = app.state.settings.frontend_dir
    if not (frontend / "index.html").is_file():
        import pytest

        pytest.skip("no front end checked out")
    r = client.get("/")
    assert r.status_code == 200 and "<html" in r.text.lower()
    if (frontend / "node_modules" / "three" / "build" / "three.module.js").is_file():
        r = client.get("/vendor/three/three.module.js")
        assert r.status_code == 200
        # the viewer's camera, three.js's OrbitControls, through the page's import map
        r = client.get("/vendor/three/addons/controls/OrbitControls.js")
        assert r.status_code == 200 and "class OrbitControls" in r.text
    assert client.get("/docs").status_code == 200
    assert client.get("/api/v1/auth/me").json()["code"] == "unauthorized"


def test_log_lines_inside_a_request_carry_its_id(app):
    import logging

    from fastapi.testclient import TestClient

    from app.main import RequestIdFilter

    records: list[logging.LogRecord] = []

    class Keep(logging.Handler):
        def emit(self, record):
            records.append(record)

    handler = Keep()
    handler.addFilter(RequestIdFilter())
    log = logging.getLogger("tests.request_ids")
    log.addHandler(handler)
    log.setLevel(logging.INFO)

    def handler_in_thread_pool():  # a sync endpoint runs on the thread pool
        log.info("inside")
        return {}

    app.add_api_route("/log-me", handler_in_thread_pool)
    app.router.routes.insert(0, app.router.routes.pop())
    try:
        with TestClient(app) as c:
            c.get("/log-me", headers={"X-Request-ID": "rid-7"})
        log.info("outside")
    finally:
        log.removeHandler(handler)
    assert [(r.getMessage(), r.request_id) for r in records] == [
        ("inside", "rid-7"),
        ("outside", "-"),
    ]
