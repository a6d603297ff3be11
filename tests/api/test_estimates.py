"""Machine estimates through the API: on fragments and blends, and in the labelling queue,
shown to non-admins only when the project shows estimates."""

from __future__ import annotations

import numpy as np

from app.motion import bvh
from app.style.effort import EffortEstimator, motion_descriptors
from tests.factories import tiny_bvh


def test_an_uploaded_takes_fragment_shows_its_estimate(client, admin, client_user, expert):
    text = tiny_bvh(60, seed=7)
    r = client.post("/api/v1/takes", files={"file": ("reach.bvh", text.encode(), "text/plain")},
                    headers=admin.headers)
    assert r.status_code == 201, r.text
    take_id = r.json()["id"]
    r = client.post(f"/api/v1/takes/{take_id}/fragments",
                    json={"start": 10, "end": 50, "action": "reach"}, headers=admin.headers)
    assert r.status_code == 201, r.text
    frag = r.json()
    want = EffortEstimator().predict(motion_descriptors(bvh.parse(text).slice(10, 50)))[0]
    got = frag["estimate"]
    np.testing.assert_allclose([got["flow"], got["weight"], got["time"]], want)
    url = f"/api/v1/fragments/{frag['id']}"
    assert client.get(url, headers=admin.headers).json()["estimate"] == got
    assert client.get("/api/v1/fragments", headers=admin.headers).json()["items"][0][
        "estimate"] == got
    # other users: hidden until the project shows estimates, here and in the labelling queue
    # (experts read no fragment records: only the queue's item and motion)
    assert client.get(url, headers=expert.headers).status_code == 403
    assert client.get(url, headers=client_user.headers).json()["estimate"] is None
    listed = client.get("/api/v1/fragments", headers=client_user.headers).json()
    assert [f["estimate"] for f in listed["items"]] == [None]
    nxt = client.get("/api/v1/labels/next?with_estimate=true", headers=expert.headers).json()
    assert nxt["item"] == {"item_type": "fragment", "item_id": frag["id"]}
    assert nxt["estimate"] is None
    assert client.put("/api/v1/project", json={"show_estimates": True},
                      headers=admin.headers).status_code == 200
    assert client.get(url, headers=client_user.headers).json()["estimate"] == got
    nxt = client.get("/api/v1/labels/next?with_estimate=true", headers=expert.headers).json()
    assert nxt["estimate"] == got


def test_openapi_documents_the_estimate_field(client):
    schemas = client.get("/api/v1/openapi.json").json()["components"]["schemas"]
    for name in ("FragmentRead", "BlendRead"):
        field = schemas[name]["properties"]["estimate"]
        assert "project shows estimates" in field["description"]
