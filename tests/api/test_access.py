"""The access table (``app.access.ACCESS``) against the routes, and the owner rules."""

from __future__ import annotations

import importlib
import re

import pytest
from fastapi.routing import APIRoute

from app.access import ACCESS
from app.main import API_PREFIX, ROUTE_MODULES
from app.tables import Job, Label, Transfer
from tests.dbfixtures import make_user
from tests.factories import BlendFactory, FragmentFactory, LabelFactory, TakeFactory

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


def test_a_row_scoped_route_answers_a_missing_row_with_404(client, admin, expert, client_user):
    """Rows scoped to their owner (``owner``, ``self``, ``item``): an admitted role asking for
    a row it cannot see gets 404, the answer of :func:`app.access.require`, never 403."""
    users = {"admin": admin, "expert": expert, "client": client_user}
    wrong, checked = [], set()
    for method, path in _routes():
        rule = ACCESS[f"{method} {path}"]
        if method != "GET" or rule.scope == "all" or "{" not in path:
            continue
        checked.add(path.removeprefix(API_PREFIX))
        url = re.sub(r"\{[^}]+\}", MISSING_ID, path)
        for role in sorted(rule.roles or ()):
            r = client.get(url, headers=users[role].headers)
            if (r.status_code, r.json().get("code")) != (404, "not_found"):
                wrong.append((path, role, r.status_code))
    assert wrong == []
    assert {"/jobs/{job_id}", "/transfers/{transfer_id}", "/takes/{take_id}",
            "/fragments/{fragment_id}/motion"} <= checked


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


def _motion(client, who, item_type: str, item_id: int) -> tuple[int, int]:
    """Statuses of the item's ``/motion`` and ``/bvh`` for ``who``."""
    base = f"/api/v1/{item_type}s/{item_id}"
    return (client.get(f"{base}/motion", headers=who.headers).status_code,
            client.get(f"{base}/bvh", headers=who.headers).status_code)


def test_an_expert_reads_the_motion_the_queue_handed_them_and_nothing_else(
    client, admin, expert, session_factory
):
    from tests.dbfixtures import make_user

    other = make_user(session_factory, "expert2", "expert")
    blend = BlendFactory()
    items = [("fragment", blend.fragment_i_id), ("fragment", blend.fragment_j_id),
             ("blend", blend.id)]
    for kind, number in items:  # nothing handed out yet: as if it did not exist
        r = client.get(f"/api/v1/{kind}s/{number}/motion", headers=expert.headers)
        assert (r.status_code, r.json()["code"]) == (404, "not_found")
        assert _motion(client, expert, kind, number) == (404, 404)
        assert _motion(client, admin, kind, number) == (200, 200)
    handed = []
    # open (the page's fetch right after GET /labels/next), then skipped
    nxt = client.get("/api/v1/labels/next", headers=expert.headers).json()
    first = (nxt["item"]["item_type"], nxt["item"]["item_id"])
    handed.append(first)
    assert client.get(nxt["motion_url"], headers=expert.headers).status_code == 200
    assert _motion(client, expert, *first) == (200, 200)
    assert client.post("/api/v1/labels/skip", json=nxt["item"],
                       headers=expert.headers).status_code == 204
    assert _motion(client, expert, *first) == (200, 200)
    # submitted (completed)
    nxt = client.get("/api/v1/labels/next", headers=expert.headers).json()
    second = (nxt["item"]["item_type"], nxt["item"]["item_id"])
    assert second != first
    handed.append(second)
    r = client.post("/api/v1/labels", json={**nxt["item"], "flow": 1, "weight": 0, "time": 0},
                    headers=expert.headers)
    assert r.status_code == 201, r.text
    assert _motion(client, expert, *second) == (200, 200)
    for kind, number in items:
        want = (200, 200) if (kind, number) in handed else (404, 404)
        assert _motion(client, expert, kind, number) == want, (kind, number)
        assert _motion(client, other, kind, number) == (404, 404), (kind, number)
    # no records and no lists of the material, whatever was handed out
    for url in ("/api/v1/fragments", f"/api/v1/fragments/{blend.fragment_i_id}",
                "/api/v1/blends", f"/api/v1/blends/{blend.id}", "/api/v1/clusters",
                "/api/v1/models", "/api/v1/evaluations", "/api/v1/transfers", "/api/v1/takes",
                f"/api/v1/takes/{MISSING_ID}/motion", "/api/v1/jobs"):
        assert client.get(url, headers=expert.headers).status_code == 403, url


def test_an_expert_reads_the_anchors_the_project_shows(client, admin, expert):
    blend = BlendFactory()
    anchor = {"factor": "flow", "pole": "bound", "item_type": "blend", "item_id": blend.id}
    assert client.put("/api/v1/anchors", json=anchor, headers=admin.headers).status_code == 200
    listed = client.get("/api/v1/anchors", headers=expert.headers).json()["items"]
    assert client.get(listed[0]["motion_url"], headers=expert.headers).status_code == 200
    assert _motion(client, expert, "blend", blend.id) == (200, 200)
    # its source fragments are not anchors
    assert _motion(client, expert, "fragment", blend.fragment_i_id) == (404, 404)
    client.put("/api/v1/project", json={"show_anchors": False}, headers=admin.headers)
    assert _motion(client, expert, "blend", blend.id) == (404, 404)
    assert _motion(client, admin, "blend", blend.id) == (200, 200)


def test_the_motion_check_of_the_labelling_hot_path_is_one_index_probe(session, expert, db):
    from app.access import _HANDED_TO

    if session.get_bind().dialect.name != "sqlite":
        pytest.skip("the plan is read with SQLite's EXPLAIN QUERY PLAN")
    compiled = _HANDED_TO.compile(session.get_bind(),
                                  compile_kwargs={"literal_binds": False})
    plan = session.connection().exec_driver_sql(
        f"EXPLAIN QUERY PLAN {compiled}", (expert.id, "f:1", 1, 0)
    ).all()
    assert len(plan) == 1, plan
    assert "INDEX ix_label_assignments_annotator_item (annotator_id=? AND item_key=?)" \
        in plan[0][-1], plan


def test_a_client_reads_the_fragments_of_the_takes_it_may_read(
    client, admin, expert, client_user, owned, session
):
    from app.tables import Take

    frags = {key: FragmentFactory(take=session.get(Take, owned[key]), action=key)
             for key in ("corpus", "demo", "mine", "theirs", "their_result")}
    listed = client.get("/api/v1/fragments", headers=client_user.headers).json()
    assert [f["action"] for f in listed["items"]] == ["corpus", "demo", "mine"]
    assert listed["total"] == 3
    assert client.get("/api/v1/fragments", headers=admin.headers).json()["total"] == 5
    for key, frag in frags.items():
        readable = key in ("corpus", "demo", "mine")
        want = 200 if readable else 404
        r = client.get(f"/api/v1/fragments/{frag.id}", headers=client_user.headers)
        assert r.status_code == want, key
        assert _motion(client, client_user, "fragment", frag.id) == (want, want), key
        assert _motion(client, admin, "fragment", frag.id) == (200, 200)
        assert client.get(f"/api/v1/fragments/{frag.id}", headers=admin.headers).status_code \
            == 200
    their = client.get(f"/api/v1/fragments?take_id={owned['theirs']}",
                       headers=owned["other"].headers).json()
    assert [f["action"] for f in their["items"]] == ["theirs"]
    # blends are labelling material, not a client's
    blend = BlendFactory()
    assert _motion(client, client_user, "blend", blend.id) == (403, 403)


def test_jobs_are_their_creators_and_the_admins(client, admin, expert, client_user, owned,
                                               session):
    from app.tables import Job

    jobs = {}
    for key, user_id in (("mine", client_user.id), ("theirs", owned["other"].id),
                         ("admin", admin.id)):
        job = Job(kind="test.record", payload={}, created_by_id=user_id)
        session.add(job)
        session.commit()
        jobs[key] = job.id
    listed = client.get("/api/v1/jobs", headers=client_user.headers).json()
    assert [j["id"] for j in listed["items"]] == [jobs["mine"]] and listed["total"] == 1
    assert client.get("/api/v1/jobs", headers=admin.headers).json()["total"] == 3
    for key, job_id in jobs.items():
        want = 200 if key == "mine" else 404
        r = client.get(f"/api/v1/jobs/{job_id}", headers=client_user.headers)
        assert (r.status_code, r.json().get("code")) == (want, None if want == 200
                                                         else "not_found"), key
        assert client.get(f"/api/v1/jobs/{job_id}", headers=admin.headers).status_code == 200
        assert client.get(f"/api/v1/jobs/{job_id}", headers=expert.headers).status_code == 403
    r = client.post(f"/api/v1/jobs/{jobs['theirs']}/cancel", headers=client_user.headers)
    assert r.status_code == 404
    r = client.post(f"/api/v1/jobs/{jobs['mine']}/cancel", headers=client_user.headers)
    assert r.status_code == 200 and r.json()["status"] == "cancelled"


# "not yours" is 404 (app.access.require): a non-admin asking for another user's job,
# transfer or label gets exactly the answer of a row that does not exist, on each database


def _row_of_another_user(kind, session, session_factory, admin, expert, client_user):
    """(owner, stranger, row id, [(method, url template, body)]) of one kind of row."""
    if kind == "label":
        owner = make_user(session_factory, "expert-owner", "expert")
        row = LabelFactory(annotator=None, annotator_id=owner.id, flow=-1.0)
        values = {"flow": 1, "weight": 0, "time": 0}
        return owner, expert, row.id, [("GET", "/api/v1/labels?annotator_id={owner}", None),
                                       ("PUT", "/api/v1/labels/{id}", values),
                                       ("DELETE", "/api/v1/labels/{id}", None)]
    owner = make_user(session_factory, "client-owner", "client")
    if kind == "job":
        row = Job(kind="test.record", payload={}, created_by_id=owner.id)
        requests = [("GET", "/api/v1/jobs/{id}", None),
                    ("POST", "/api/v1/jobs/{id}/cancel", None)]
    else:
        take = TakeFactory(name="theirs", created_by_id=owner.id)
        result = TakeFactory(name="their-result", source="transfer", created_by_id=owner.id)
        row = Transfer(input_take_id=take.id, result_take_id=result.id, status="succeeded",
                       created_by_id=owner.id, target={"flow": 0.0, "weight": 0.0, "time": 0.0})
        requests = [("GET", "/api/v1/transfers/{id}", None),
                    ("GET", "/api/v1/transfers/{id}/bvh", None)]
    session.add(row)
    session.commit()
    return owner, client_user, row.id, requests


@pytest.mark.parametrize("kind", ["job", "transfer", "label"])
def test_another_users_row_answers_as_a_missing_row(
    kind, client, admin, expert, client_user, session, session_factory
):
    owner, stranger, row_id, requests = _row_of_another_user(
        kind, session, session_factory, admin, expert, client_user
    )
    for method, template, body in requests:
        if "{owner}" in template:  # a list filtered to another user's rows
            url = template.format(owner=owner.id)
            r = client.request(method, url, headers=stranger.headers)
            assert (r.status_code, r.json()["code"]) == (404, "not_found"), (method, url)
            continue
        url, missing = template.format(id=row_id), template.format(id=MISSING_ID)
        kwargs = {"json": body} if body is not None else {}
        gone = client.request(method, missing, headers=stranger.headers, **kwargs)
        r = client.request(method, url, headers=stranger.headers, **kwargs)
        assert (gone.status_code, gone.json()["code"]) == (404, "not_found"), (method, missing)
        assert r.status_code == 404, (method, url, r.text)
        # the same body as for no row at all, but for the id: existence is not revealed
        assert r.json() == {"code": "not_found",
                            "detail": gone.json()["detail"].replace(MISSING_ID, str(row_id))}
        if method == "GET":
            assert client.get(url, headers=owner.headers).status_code == 200, url
            assert client.get(url, headers=admin.headers).status_code == 200, url
    # nothing was changed by the refused requests
    session.expire_all()
    if kind == "job":
        assert session.get(Job, row_id).status == "queued"
        assert client.get("/api/v1/jobs", headers=stranger.headers).json()["total"] == 0
    elif kind == "transfer":
        assert client.get("/api/v1/transfers", headers=stranger.headers).json()["total"] == 0
    else:
        assert session.get(Label, row_id).flow == -1.0
