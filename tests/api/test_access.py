"""The access table (``app.access.ACCESS``) against the routes, and the owner rules."""

from __future__ import annotations

import importlib
import re

import pytest
from fastapi.routing import APIRoute

from app.access import ACCESS
from app.main import API_PREFIX, ROUTE_MODULES
from app.models import Transfer
from tests.factories import TakeFactory

MISSING_ID = "999999"
# Routes that authenticate inside the endpoint, after the body is validated (the labelling
# hot path, see app.api.deps.authenticate_here): a valid body, so the role check is reached.
VALID_BODIES = {
    "POST /api/v1/labels": {"item_type": "fragment", "item_id": 999999,
                            "flow": 0, "weight": 0, "time": 0},
}


def _routes() -> list[tuple[str, str]]:
    out = []
    for name in ROUTE_MODULES:
        module = importlib.import_module(f"app.api.routes.{name}")
        for route in module.router.routes:
            if isinstance(route, APIRoute):
                out += [(m, API_PREFIX + route.path) for m in sorted(route.methods)]
    return out


def test_every_route_is_in_the_table_and_nothing_else():
    routes = {f"{m} {p}" for m, p in _routes()}
    assert sorted(routes - set(ACCESS)) == []  # a new route needs a rule
    assert sorted(set(ACCESS) - routes) == []  # a rule for a route that is gone


def test_each_role_is_admitted_exactly_where_the_table_says(client, admin, expert, client_user):
    """Every route, every role: refused with 403 where the table leaves the role out, never
    403 where it admits it; without credentials 401 unless the route needs no login."""
    users = {"admin": admin, "expert": expert, "client": client_user}
    wrong = []
    for method, path in _routes():
        rule = ACCESS[f"{method} {path}"]
        url = re.sub(r"\{[^}]+\}", MISSING_ID, path)
        body = {"json": VALID_BODIES.get(f"{method} {path}", {})} if method in (
            "POST", "PUT") else {}
        anonymous = client.request(method, url, **body).status_code
        if rule.roles is not None and anonymous != 401:
            wrong.append((method, path, "anonymous", anonymous))
        if rule.roles is None and anonymous in (401, 403):
            wrong.append((method, path, "anonymous", anonymous))
        for role, user in users.items():
            status = client.request(method, url, headers=user.headers, **body).status_code
            admitted = rule.roles is None or role in rule.roles
            if (status == 403) == admitted or status == 401 or status >= 500:
                wrong.append((method, path, role, status))
        client.cookies.clear()
    assert wrong == []


@pytest.fixture
def owned(session, admin, client_user, session_factory):
    """Takes and transfers of two clients and an admin."""
    from tests.dbfixtures import make_user

    other = make_user(session_factory, "client2", "client")
    corpus = TakeFactory(name="corpus", created_by_id=admin.id)
    demo = TakeFactory(name="demo", source="demo", created_by_id=None)
    mine = TakeFactory(name="mine", created_by_id=client_user.id)
    my_result = TakeFactory(name="my-result", source="transfer", created_by_id=client_user.id)
    admin_result = TakeFactory(name="admin-result", source="transfer", created_by_id=admin.id)
    theirs = TakeFactory(name="theirs", created_by_id=other.id)
    their_result = TakeFactory(name="their-result", source="transfer", created_by_id=other.id)
    their_transfer = Transfer(input_take_id=theirs.id, result_take_id=their_result.id,
                              status="succeeded", created_by_id=other.id,
                              target={"flow": 0.0, "weight": 0.0, "time": 0.0})
    session.add(their_transfer)
    session.commit()
    return {
        "other": other, "corpus": corpus.id, "demo": demo.id, "mine": mine.id,
        "my_result": my_result.id, "admin_result": admin_result.id, "theirs": theirs.id,
        "their_result": their_result.id, "their_transfer": their_transfer.id,
    }


def _names(client, who, **params) -> list[str]:
    r = client.get("/api/v1/takes", headers=who.headers, params=params)
    assert r.status_code == 200, r.text
    assert r.json()["total"] == len(r.json()["items"])
    return [t["name"] for t in r.json()["items"]]


def test_a_client_reads_its_own_takes_and_results_and_the_corpus(
    client, admin, expert, client_user, owned
):
    assert _names(client, client_user) == ["corpus", "demo", "mine", "my-result"]
    assert _names(client, client_user, source="transfer") == ["my-result"]
    other_names = _names(client, owned["other"], source="transfer")
    assert other_names == ["their-result"]
    assert len(_names(client, admin)) == 7
    for key in ("corpus", "demo", "mine", "my_result"):
        for tail in ("", "/bvh", "/motion"):
            r = client.get(f"/api/v1/takes/{owned[key]}{tail}", headers=client_user.headers)
            assert r.status_code == 200, (key, tail, r.text)
    for key in ("theirs", "their_result", "admin_result"):
        for tail in ("", "/bvh", "/motion", "/suggested-fragments"):
            r = client.get(f"/api/v1/takes/{owned[key]}{tail}", headers=client_user.headers)
            assert (r.status_code, r.json()["code"]) == (404, "not_found"), (key, tail)
            assert client.get(f"/api/v1/takes/{owned[key]}{tail}",
                              headers=admin.headers).status_code == 200
    # experts label blind: no takes at all
    assert client.get("/api/v1/takes", headers=expert.headers).status_code == 403
    r = client.get(f"/api/v1/takes/{owned['corpus']}/bvh", headers=expert.headers)
    assert r.status_code == 403


def test_another_clients_transfer_and_its_result_stay_private(client, admin, client_user, owned):
    transfer = owned["their_transfer"]
    for url in (f"/api/v1/transfers/{transfer}", f"/api/v1/transfers/{transfer}/bvh",
                f"/api/v1/takes/{owned['their_result']}/bvh"):
        assert client.get(url, headers=client_user.headers).status_code == 404, url
        assert client.get(url, headers=owned["other"].headers).status_code == 200, url
        assert client.get(url, headers=admin.headers).status_code == 200, url
    assert client.get("/api/v1/transfers", headers=client_user.headers).json()["total"] == 0
    r = client.post("/api/v1/transfers", headers=client_user.headers,
                    json={"take_id": owned["theirs"], "target": {"flow": 1, "weight": 0,
                                                                 "time": 0}})
    assert (r.status_code, r.json()["code"]) == (404, "not_found")
