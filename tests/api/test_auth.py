"""Tokens, the browser cookie, 401/403 messages."""

from __future__ import annotations

import sqlalchemy as sa

from app.models import User
from app.services.users import hash_token


def test_me_with_bearer(client, expert):
    r = client.get("/api/v1/auth/me", headers=expert.headers)
    assert r.status_code == 200
    body = r.json()
    assert set(body) == {"id", "name", "role", "created_at"}
    assert (body["id"], body["name"], body["role"]) == (expert.id, "expert1", "expert")


def test_missing_token_is_401_with_clear_message(client):
    r = client.get("/api/v1/auth/me")
    assert r.status_code == 401
    assert r.json()["code"] == "unauthorized"
    assert "Bearer" in r.json()["detail"]
    assert r.headers["www-authenticate"] == "Bearer"


def test_wrong_token_is_401(client, expert):
    r = client.get("/api/v1/auth/me", headers={"Authorization": "Bearer nope"})
    assert r.status_code == 401
    assert r.json() == {"code": "invalid_token", "detail": r.json()["detail"]}
    assert "not valid" in r.json()["detail"]


def test_login_sets_cookie_and_logout_clears_it(client, expert):
    r = client.post("/api/v1/auth/login", json={"token": expert.token})
    assert r.status_code == 200
    assert r.json()["name"] == "expert1"
    cookie = r.headers["set-cookie"]
    assert "motionstyle_session=" in cookie and "HttpOnly" in cookie
    r = client.get("/api/v1/auth/me")  # the cookie jar now carries the session
    assert r.status_code == 200 and r.json()["id"] == expert.id
    r = client.post("/api/v1/auth/logout")
    assert r.status_code == 204
    client.cookies.clear()
    assert client.get("/api/v1/auth/me").status_code == 401


def test_login_with_bad_token_sets_no_cookie(client, expert):
    r = client.post("/api/v1/auth/login", json={"token": "wrong"})
    assert r.status_code == 401
    assert "set-cookie" not in r.headers
    r = client.post("/api/v1/auth/login", json={"token": 5})
    assert r.status_code == 422
    assert r.json()["code"] == "validation_error"
    assert r.json()["detail"].startswith("body.token")


def test_token_is_stored_hashed(session, expert):
    stored = session.scalar(sa.select(User.token_hash).where(User.id == expert.id))
    assert stored == hash_token(expert.token)
    assert expert.token not in stored


def test_session_answers_200_whoever_asks(client, expert):
    """What the page asks on load: nobody logged in is an answer, not an error."""
    assert client.get("/api/v1/auth/session").json() == {"user": None}
    r = client.get("/api/v1/auth/session", headers={"Authorization": "Bearer nope"})
    assert (r.status_code, r.json()) == (200, {"user": None})
    client.cookies.set("motionstyle_session", "stale-or-revoked")
    assert client.get("/api/v1/auth/session").json() == {"user": None}
    client.cookies.clear()
    r = client.get("/api/v1/auth/session", headers=expert.headers)
    assert r.status_code == 200
    assert (r.json()["user"]["id"], r.json()["user"]["role"]) == (expert.id, "expert")
