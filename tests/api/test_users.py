"""User administration."""

from __future__ import annotations

import sqlalchemy as sa

from app.models import User


def test_admin_creates_user_and_token_works(client, admin, session):
    r = client.post("/api/v1/users", json={"name": "ada", "role": "expert"}, headers=admin.headers)
    assert r.status_code == 201
    body = r.json()
    assert set(body) == {"user", "token"}
    assert body["user"]["name"] == "ada" and body["user"]["role"] == "expert"
    me = client.get("/api/v1/auth/me", headers={"Authorization": f"Bearer {body['token']}"})
    assert me.json()["id"] == body["user"]["id"]
    assert session.scalar(sa.select(sa.func.count()).select_from(User)) == 2


def test_list_users_paginated(client, admin, expert, expert2):
    r = client.get("/api/v1/users?limit=2", headers=admin.headers)
    assert r.status_code == 200
    body = r.json()
    assert body["total"] == 3
    assert [u["name"] for u in body["items"]] == ["root", "expert1"]
    r = client.get("/api/v1/users?limit=2&offset=2", headers=admin.headers)
    assert [u["name"] for u in r.json()["items"]] == ["expert2"]
    r = client.get("/api/v1/users?role=expert", headers=admin.headers)
    assert r.json()["total"] == 2


def test_non_admin_cannot_manage_users(client, expert, client_user, session):
    for who in (expert, client_user):
        r = client.post("/api/v1/users", json={"name": "x", "role": "admin"}, headers=who.headers)
        assert r.status_code == 403
        assert r.json()["code"] == "forbidden"
        assert "admin" in r.json()["detail"]
        assert client.get("/api/v1/users", headers=who.headers).status_code == 403
    assert session.scalar(sa.select(sa.func.count()).select_from(User)) == 2


def test_bad_user_bodies_write_nothing(client, admin, session):
    cases = [
        {"name": "x", "role": "superuser"},
        {"name": "", "role": "expert"},
        {"name": "has space", "role": "expert"},
        {"role": "expert"},
        {"name": 3, "role": "expert"},
    ]
    for body in cases:
        r = client.post("/api/v1/users", json=body, headers=admin.headers)
        assert r.status_code == 422, body
        assert r.json()["code"] == "validation_error"
    r = client.post("/api/v1/users", json={"name": "root", "role": "expert"}, headers=admin.headers)
    assert r.status_code == 409
    assert r.json()["code"] == "user_exists"
    assert session.scalar(sa.select(sa.func.count()).select_from(User)) == 1


def test_list_limit_bounds(client, admin):
    assert client.get("/api/v1/users?limit=501", headers=admin.headers).status_code == 422
    assert client.get("/api/v1/users?limit=0", headers=admin.headers).status_code == 422
    r = client.get("/api/v1/users?offset=-1", headers=admin.headers)
    assert r.status_code == 422
    assert r.json()["detail"].startswith("query.offset")


def test_cli_users_create_prints_token_once(tmp_path, monkeypatch, capsys):
    from app.cli import main
    from app.db import build_engine, build_session_factory
    from app.services.users import authenticate
    from app.settings import get_settings

    url = f"sqlite:///{tmp_path / 'cli.db'}"
    monkeypatch.setenv("MOTIONSTYLE_DATABASE_URL", url)
    get_settings.cache_clear()
    try:
        assert main(["db", "upgrade"]) == 0
        assert main(["users", "create", "carla", "--role", "expert"]) == 0
        out = capsys.readouterr().out
        token = out.split("token (shown only now): ")[1].split()[0]
        assert "#login=" + token in out
        engine = build_engine(url)
        with build_session_factory(engine)() as s:
            assert authenticate(s, token).name == "carla"
        engine.dispose()
        assert main(["users", "create", "carla", "--role", "expert"]) == 1
        assert "already exists" in capsys.readouterr().err
        assert main(["db", "downgrade", "base"]) == 0
    finally:
        get_settings.cache_clear()
