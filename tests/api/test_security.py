"""Security headers on every response; LIKE wildcards in searches are literal."""

from __future__ import annotations

import base64
import hashlib
import json
import re

import pytest

from app.settings import REPO_ROOT
from tests.factories import tiny_bvh

HEADERS = {
    "x-frame-options": "DENY",
    "x-content-type-options": "nosniff",
    "referrer-policy": "no-referrer",
}


def _directives(policy: str) -> dict[str, list[str]]:
    return {d.split()[0]: d.split()[1:] for d in policy.split("; ")}


@pytest.mark.parametrize(
    "path", ["/api/v1/auth/me", "/api/v1/takes", "/healthz", "/api/v1/openapi.json",
             "/api/v1/takes/999999"]
)
def test_api_answers_carry_the_headers(client, admin, path):
    r = client.get(path, headers=admin.headers)
    for name, value in HEADERS.items():
        assert r.headers[name] == value, (path, name)
    csp = _directives(r.headers["content-security-policy"])
    assert csp["frame-ancestors"] == ["'none'"]
    assert csp["default-src"] == ["'self'"]


def test_errors_and_unauthenticated_answers_carry_the_headers(client):
    r = client.get("/api/v1/takes")
    assert r.status_code == 401
    assert r.headers["x-frame-options"] == "DENY"
    r = client.post("/api/v1/takes", content=b"x" * 100, headers={"content-length": str(10**9)})
    assert r.status_code == 413
    assert r.headers["x-content-type-options"] == "nosniff"


def test_page_policy_allows_exactly_what_the_front_end_uses(client):
    r = client.get("/")
    assert r.status_code == 200 and "<script" in r.text
    csp = _directives(r.headers["content-security-policy"])
    assert csp["style-src"] == ["'self'"]  # no inline styles in index.html
    assert not re.search(r"<style|\sstyle=", r.text)
    assert "'unsafe-inline'" not in csp["script-src"] and "'unsafe-eval'" not in csp["script-src"]
    inline = re.findall(r"<script(?![^>]*\bsrc=)[^>]*>(.*?)</script>", r.text, re.S)
    assert inline, "index.html has an inline script the policy must allow"
    for body in inline:
        digest = base64.b64encode(hashlib.sha256(body.encode()).digest()).decode()
        assert f"'sha256-{digest}'" in csp["script-src"]
    # every module and the vendored three.js come from this origin: a bare specifier only
    # through the page's import map, whose every address is a path on this origin
    for src in re.findall(r'src="([^"]+)"', r.text):
        assert src.startswith("/"), src
    maps = re.findall(r'<script type="importmap">(.*?)</script>', r.text, re.S)
    imports = json.loads(maps[0])["imports"] if maps else {}
    assert all(target.startswith("/") for target in imports.values()), imports

    def mapped(spec: str) -> bool:
        return spec in imports or any(
            k.endswith("/") and spec.startswith(k) for k in imports
        )

    for js in (REPO_ROOT / "frontend").rglob("*.js"):
        if "node_modules" in js.parts:
            continue
        text = js.read_text()
        specs = re.findall(r'^import\s[^;]*?from\s+"([^"]+)"', text, re.M)
        specs += re.findall(r'\bimport\(\s*"([^"]+)"', text)
        for spec in specs:
            assert spec.startswith(("/", "./", "../")) or mapped(spec), (js.name, spec)
    assert csp["img-src"] == ["'self'", "data:"]  # the favicon is a data: URL


def test_docs_page_gets_its_own_policy(client):
    r = client.get("/docs")
    assert r.status_code == 200
    csp = _directives(r.headers["content-security-policy"])
    assert "https://cdn.jsdelivr.net" in csp["script-src"]
    assert csp["frame-ancestors"] == ["'none'"]


def _upload(client, who, name):
    r = client.post(
        "/api/v1/takes", files={"file": ("t.bvh", tiny_bvh().encode(), "text/plain")},
        data={"name": name}, headers=who.headers,
    )
    assert r.status_code == 201, r.text


@pytest.mark.parametrize(
    ("q", "expected"),
    [("%", ["100% walk"]), ("_", ["slow_run"]), ("\\", ["back\\slash"]), ("walk", ["100% walk"]),
     ("w_l", []), ("1%w", []), ("0% W", ["100% walk"])],
)
def test_search_wildcards_are_literal(client, admin, q, expected):
    for name in ("100% walk", "slow_run", "back\\slash", "plain"):
        _upload(client, admin, name)
    r = client.get("/api/v1/takes", params={"q": q}, headers=admin.headers)
    assert r.status_code == 200
    assert [t["name"] for t in r.json()["items"]] == expected
    assert r.json()["total"] == len(expected)
