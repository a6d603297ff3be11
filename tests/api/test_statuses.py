"""Authorisation comes before body errors, and each route documents what it can answer."""

from __future__ import annotations

import pytest
from fastapi.routing import APIRoute

from app.api.deps import get_token
from app.api.routing import AppRoute

BAD_JSON = [b"\xff", b"{", b'{"name": "x", "role": ']


def _post_raw(client, path, data: bytes, who=None, content_type="application/json"):
    headers = {"Content-Type": content_type, **(who.headers if who else {})}
    return client.post(path, content=data, headers=headers)


@pytest.mark.parametrize("data", BAD_JSON)
def test_a_body_that_is_not_json_is_checked_after_the_role(client, admin, expert, data):
    r = _post_raw(client, "/api/v1/users", data, expert)
    assert r.status_code == 403, r.text
    assert r.json()["code"] == "forbidden"
    r = _post_raw(client, "/api/v1/users", data)
    assert r.status_code == 401 and r.json()["code"] == "unauthorized"
    r = _post_raw(client, "/api/v1/users", data, admin)
    assert r.status_code == 422, r.text
    assert r.json()["code"] == "validation_error"


def test_unreadable_multipart_is_checked_after_the_role(client, admin, expert):
    broken = b"--xyz\r\nContent-Disposition: form-data; name=\"file\"\r\n"  # never ends
    ctype = "multipart/form-data; boundary=xyz"
    r = _post_raw(client, "/api/v1/takes", broken, expert, ctype)
    assert r.status_code == 403, r.text
    r = _post_raw(client, "/api/v1/takes", broken, admin, ctype)
    assert r.status_code == 422, r.text
    assert set(r.json()) == {"code", "detail"}


def _calls(dependant) -> set:
    out = set()
    for dep in dependant.dependencies:
        out.add(dep.call)
        out |= _calls(dep)
    return out


def _api_routes(app) -> list[tuple[str, APIRoute]]:
    """``(schema path, route)`` of every route under ``/api/v1``, from the route modules
    (the application keeps included routers as wrappers)."""
    import importlib

    from app.main import API_PREFIX, ROUTE_MODULES

    out = []
    for name in ROUTE_MODULES:
        module = importlib.import_module(f"app.api.routes.{name}")
        out += [(API_PREFIX + r.path, r) for r in module.router.routes if isinstance(r, APIRoute)]
    assert len(out) > 50
    return out


def test_every_api_route_uses_the_app_route_class(app):
    assert [p for p, r in _api_routes(app) if not isinstance(r, AppRoute)] == []


def test_each_operation_documents_the_statuses_it_can_answer(app):
    """Walks the schema: what a route's parameters and dependencies can produce is listed."""
    paths = app.openapi()["paths"]
    missing = []
    for path, route in _api_routes(app):
        calls = _calls(route.dependant)
        expected = {"503"}  # every API route reads the database
        if get_token in calls:
            expected.add("401")
        if any(getattr(c, "__qualname__", "").startswith("require_roles.") for c in calls):
            expected.add("403")
        if route.dependant.path_params:
            expected |= {"404", "422"}
        if route.dependant.query_params or route.dependant.header_params or route.body_field:
            expected.add("422")
        if route.body_field is not None:
            expected.add("413")
        for method in route.methods:
            documented = set(paths[path][method.lower()]["responses"])
            assert "400" not in documented, (method, path)
            if expected - documented:
                missing.append((method, path, sorted(expected - documented)))
    assert missing == []
