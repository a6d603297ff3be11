"""Tokens, one-time login codes, server-side sessions, the browser cookie, 401/403 messages."""

from __future__ import annotations

import hashlib
import threading
from datetime import UTC, datetime, timedelta

import pytest
import sqlalchemy as sa

from app.errors import Unauthorized
from app.services import auth
from app.settings import Settings
from app.tables import ApiToken, LoginCode, User, UserSession
from tests.dbfixtures import TEST_SECRET_KEY

COOKIE = "motionstyle_session"


def _code(session_factory, user_id: int, **kwargs) -> str:
    with session_factory() as s:
        return auth.create_login_code(s, user_id, secret=TEST_SECRET_KEY, ttl_s=600, **kwargs)[1]


def _count(session, model) -> int:
    session.expire_all()
    return session.scalar(sa.select(sa.func.count()).select_from(model))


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


def test_a_login_code_opens_a_session_once_and_logout_ends_it(
    client, expert, session, session_factory
):
    code = _code(session_factory, expert.id)
    r = client.post("/api/v1/auth/login", json={"code": code})
    assert r.status_code == 200
    assert r.json()["name"] == "expert1"
    cookie = r.headers["set-cookie"]
    assert "motionstyle_session=" in cookie and "HttpOnly" in cookie
    session_id = client.cookies[COOKIE]
    assert session_id not in (code, expert.token)
    stored = session.scalar(sa.select(UserSession.session_hash))
    assert stored == auth.keyed_hash(TEST_SECRET_KEY, session_id)
    r = client.get("/api/v1/auth/me")  # the cookie jar now carries the session
    assert r.status_code == 200 and r.json()["id"] == expert.id

    # the code worked once: a second exchange is refused and sets no cookie
    client.cookies.clear()
    r = client.post("/api/v1/auth/login", json={"code": code})
    assert r.status_code == 401
    assert r.json()["code"] == "invalid_login_code"
    assert "already used" in r.json()["detail"]
    assert "set-cookie" not in r.headers
    assert _count(session, UserSession) == 1

    client.cookies.set(COOKIE, session_id)
    r = client.post("/api/v1/auth/logout")
    assert r.status_code == 204
    assert _count(session, UserSession) == 0
    client.cookies.set(COOKIE, session_id)  # the same cookie value, kept by the browser
    r = client.get("/api/v1/auth/me")
    assert (r.status_code, r.json()["code"]) == (401, "invalid_session")
    assert client.get("/api/v1/auth/session").json() == {"user": None}


def test_an_expired_code_does_not_log_in(client, expert, session, session_factory):
    past = datetime.now(UTC) - timedelta(minutes=11)  # issued 11 minutes ago, 10 minute life
    code = _code(session_factory, expert.id, now=past)
    r = client.post("/api/v1/auth/login", json={"code": code})
    assert (r.status_code, r.json()["code"]) == (401, "invalid_login_code")
    assert "set-cookie" not in r.headers
    assert _count(session, UserSession) == 0
    assert session.scalar(sa.select(LoginCode.used_at)) is None


def test_login_code_expiry_follows_the_clock(session_factory, expert):
    t0 = datetime(2026, 12, 18, 9, 0, tzinfo=UTC)
    with session_factory() as s:
        _row, code = auth.create_login_code(s, expert.id, secret=TEST_SECRET_KEY, ttl_s=600, now=t0)
        with pytest.raises(Unauthorized):
            auth.login_with_code(s, code, secret=TEST_SECRET_KEY, session_ttl_s=60,
                                 now=t0 + timedelta(seconds=600))
        user, session_id, row = auth.login_with_code(
            s, code, secret=TEST_SECRET_KEY, session_ttl_s=60, now=t0 + timedelta(seconds=599)
        )
        assert user.id == expert.id and row.expires_at == t0 + timedelta(seconds=659)
        assert auth.authenticate_session(
            s, session_id, secret=TEST_SECRET_KEY, now=t0 + timedelta(seconds=658)
        ).id == expert.id
        with pytest.raises(Unauthorized):
            auth.authenticate_session(s, session_id, secret=TEST_SECRET_KEY,
                                      now=t0 + timedelta(seconds=659))


def test_an_expired_session_is_401(client, expert, session, session_factory):
    client.post("/api/v1/auth/login", json={"code": _code(session_factory, expert.id)})
    assert client.get("/api/v1/auth/me").status_code == 200
    past = datetime.now(UTC) - timedelta(seconds=1)
    session.execute(sa.update(UserSession).values(expires_at=past))
    session.commit()
    r = client.get("/api/v1/auth/me")
    assert (r.status_code, r.json()["code"]) == (401, "invalid_session")


def test_two_claims_of_one_code_open_one_session(session_factory, expert, session):
    code = _code(session_factory, expert.id)
    results: list[str] = []
    barrier = threading.Barrier(6)

    def claim() -> None:
        with session_factory() as s:
            barrier.wait()
            try:
                auth.login_with_code(s, code, secret=TEST_SECRET_KEY, session_ttl_s=60)
                results.append("ok")
            except Unauthorized:
                results.append("refused")

    threads = [threading.Thread(target=claim) for _ in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sorted(results) == ["ok"] + ["refused"] * 5
    assert _count(session, UserSession) == 1


def test_login_body_is_a_code(client, expert):
    r = client.post("/api/v1/auth/login", json={"code": "wrong"})
    assert r.status_code == 401
    assert "set-cookie" not in r.headers
    r = client.post("/api/v1/auth/login", json={"code": expert.token})  # an API token is no code
    assert r.status_code == 401
    r = client.post("/api/v1/auth/login", json={"code": 5})
    assert r.status_code == 422
    assert r.json()["code"] == "validation_error"
    assert r.json()["detail"].startswith("body.code")
    assert client.post("/api/v1/auth/login", json={"token": expert.token}).status_code == 422


def test_tokens_are_stored_with_a_keyed_hash(session, expert):
    stored = session.scalar(sa.select(ApiToken.token_hash).where(ApiToken.user_id == expert.id))
    assert stored == auth.keyed_hash(TEST_SECRET_KEY, expert.token)
    assert stored != hashlib.sha256(expert.token.encode()).hexdigest()
    assert expert.token not in stored
    assert session.scalar(sa.select(User.token_hash).where(User.id == expert.id)) != stored


def test_a_migrated_sha256_token_works_and_is_rehashed(client, session, expert):
    legacy = "a-token-from-before-0006"
    session.add(ApiToken(user_id=expert.id, name="old", scheme="sha256",
                         token_hash=hashlib.sha256(legacy.encode()).hexdigest()))
    session.commit()
    r = client.get("/api/v1/auth/me", headers={"Authorization": f"Bearer {legacy}"})
    assert r.status_code == 200 and r.json()["id"] == expert.id
    session.expire_all()
    row = session.scalar(sa.select(ApiToken).where(ApiToken.name == "old"))
    assert (row.scheme, row.token_hash) == ("hmac-sha256", auth.keyed_hash(TEST_SECRET_KEY, legacy))
    r = client.get("/api/v1/auth/me", headers={"Authorization": f"Bearer {legacy}"})
    assert r.status_code == 200


def test_admin_lists_rotates_and_revokes_tokens(client, admin, expert):
    base = f"/api/v1/users/{expert.id}/tokens"
    r = client.get(base, headers=admin.headers)
    assert r.status_code == 200
    [default] = r.json()["items"]
    assert (default["name"], default["revoked_at"]) == ("default", None)
    assert default["expires_at"] is None
    assert set(default) == {"id", "user_id", "name", "created_at", "expires_at", "revoked_at"}

    r = client.post(base, json={"name": "ci", "expires_in_days": 30}, headers=admin.headers)
    assert r.status_code == 201
    ci, ci_token = r.json()["api_token"], r.json()["token"]
    assert ci["expires_at"] is not None
    ci_headers = {"Authorization": f"Bearer {ci_token}"}
    assert client.get("/api/v1/auth/me", headers=ci_headers).status_code == 200

    r = client.post(f"{base}/{default['id']}/rotate", json={}, headers=admin.headers)
    assert r.status_code == 201
    new_headers = {"Authorization": f"Bearer {r.json()['token']}"}
    assert r.json()["api_token"]["name"] == "default"
    assert client.get("/api/v1/auth/me", headers=expert.headers).status_code == 401
    assert client.get("/api/v1/auth/me", headers=new_headers).status_code == 200

    r = client.post(f"{base}/{ci['id']}/revoke", headers=admin.headers)
    assert r.status_code == 200 and r.json()["revoked_at"] is not None
    r = client.get("/api/v1/auth/me", headers=ci_headers)
    assert (r.status_code, r.json()["code"]) == (401, "invalid_token")
    assert len(client.get(base, headers=admin.headers).json()["items"]) == 3

    other = f"/api/v1/users/{admin.id}/tokens/{ci['id']}/revoke"  # not the admin's token
    assert client.post(other, headers=admin.headers).status_code == 404
    assert client.get(base, headers=new_headers).status_code == 403  # experts manage none


def test_an_expired_token_is_401(client, session, expert):
    session.execute(sa.update(ApiToken).values(expires_at=datetime.now(UTC) - timedelta(seconds=1)))
    session.commit()
    r = client.get("/api/v1/auth/me", headers=expert.headers)
    assert (r.status_code, r.json()["code"]) == (401, "invalid_token")
    assert "expired" in r.json()["detail"]


def test_admin_makes_a_login_link(client, admin, expert, client_user):
    r = client.post(f"/api/v1/users/{expert.id}/login-codes", headers=admin.headers)
    assert r.status_code == 201
    body = r.json()
    assert set(body) == {"code", "link", "expires_at"}
    assert body["link"] == f"http://testserver/#login={body['code']}"
    expires = datetime.fromisoformat(body["expires_at"])
    assert timedelta(minutes=9) < expires - datetime.now(UTC) <= timedelta(minutes=10)
    r = client.post("/api/v1/auth/login", json={"code": body["code"]})
    assert r.status_code == 200 and r.json()["id"] == expert.id
    r = client.post(f"/api/v1/users/{expert.id}/login-codes", headers=client_user.headers)
    assert r.status_code == 403
    assert client.post("/api/v1/users/999999/login-codes", headers=admin.headers).status_code == 404


def test_session_answers_200_whoever_asks(client, expert):
    """What the page asks on load: nobody logged in is an answer, not an error."""
    assert client.get("/api/v1/auth/session").json() == {"user": None}
    r = client.get("/api/v1/auth/session", headers={"Authorization": "Bearer nope"})
    assert (r.status_code, r.json()) == (200, {"user": None})
    client.cookies.set(COOKIE, "stale-or-revoked")
    assert client.get("/api/v1/auth/session").json() == {"user": None}
    client.cookies.clear()
    r = client.get("/api/v1/auth/session", headers=expert.headers)
    assert r.status_code == 200
    assert (r.json()["user"]["id"], r.json()["user"]["role"]) == (expert.id, "expert")


@pytest.mark.parametrize("value", ["", "changeme", "secret", "short-but-random-7f3a"])
def test_production_refuses_a_placeholder_secret(value, tmp_path):
    with pytest.raises(ValueError, match="MOTIONSTYLE_SECRET_KEY"):
        Settings(environment="production", secret_key=value, var_dir=tmp_path)


def test_secret_outside_production(tmp_path):
    good = "x7" * 24
    assert Settings(environment="production", secret_key=good, var_dir=tmp_path).secret == good
    a, b = Settings(environment="test", var_dir=tmp_path), Settings(environment="test")
    assert len(a.secret) >= 32 and a.secret != b.secret  # tests: a fresh one each time
    assert not (tmp_path / "secret_key").exists()
    dev = Settings(environment="development", var_dir=tmp_path / "var")
    assert (tmp_path / "var" / "secret_key").read_text().strip() == dev.secret
    assert Settings(environment="development", var_dir=tmp_path / "var").secret == dev.secret
