"""User administration."""

from __future__ import annotations

import sqlalchemy as sa

from app.tables import User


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


def test_cli_users_tokens_and_login_codes(tmp_path, monkeypatch, capsys):
    from app.cli import main
    from app.db import build_engine, build_session_factory
    from app.services.auth import authenticate_token, keyed_hash
    from app.settings import get_settings
    from app.tables import LoginCode

    url = f"sqlite:///{tmp_path / 'cli.db'}"
    monkeypatch.setenv("MOTIONSTYLE_DATABASE_URL", url)
    monkeypatch.setenv("MOTIONSTYLE_VAR_DIR", str(tmp_path / "var"))  # the dev secret's home
    get_settings.cache_clear()
    engine = build_engine(url)
    try:
        secret = get_settings().secret

        def works(token: str) -> bool:
            with build_session_factory(engine)() as s:
                try:
                    return authenticate_token(s, token, secret=secret).name == "carla"
                except Exception:  # noqa: BLE001 - Unauthorized
                    return False

        assert main(["db", "upgrade"]) == 0
        assert main(["users", "create", "carla", "--role", "expert"]) == 0
        out = capsys.readouterr().out
        token = out.split("token (shown only now): ")[1].split()[0]
        assert "#login=" not in out  # a token never goes into a link
        assert works(token)
        assert main(["users", "create", "carla", "--role", "expert"]) == 1
        assert "already exists" in capsys.readouterr().err

        assert main(["users", "login-code", "carla"]) == 0
        code = capsys.readouterr().out.split("#login=")[1].split()[0]
        with build_session_factory(engine)() as s:
            row = s.scalar(sa.select(LoginCode))
            assert row.code_hash == keyed_hash(secret, code) and row.used_at is None

        assert main(["users", "tokens", "create", "carla", "--token-name", "ci",
                     "--expires-days", "7"]) == 0
        ci = capsys.readouterr().out.split("token (shown only now): ")[1].split()[0]
        assert works(ci)
        assert main(["users", "tokens", "list", "carla"]) == 0
        listing = capsys.readouterr().out.splitlines()
        assert [line.split("\t")[1] for line in listing] == ["ci", "default"]
        assert "expires" in listing[0]
        default_id, ci_id = int(listing[1].split()[0]), int(listing[0].split()[0])
        assert main(["users", "tokens", "rotate", "carla", str(default_id)]) == 0
        rotated = capsys.readouterr().out.split("token (shown only now): ")[1].split()[0]
        assert works(rotated) and not works(token)
        assert main(["users", "tokens", "revoke", "carla", str(ci_id)]) == 0
        assert "revoked" in capsys.readouterr().out
        assert not works(ci)
        assert main(["users", "tokens", "revoke", "carla", "9999"]) == 1
        assert main(["db", "downgrade", "base"]) == 0
    finally:
        engine.dispose()
        get_settings.cache_clear()
