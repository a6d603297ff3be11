"""The whole workflow through the API, on SQLite and PostgreSQL.

upload -> fragments -> matching -> blends -> labels by two experts -> train -> evaluate ->
transfer -> download a BVH that the motion core re-reads. Jobs run by draining the queue.
"""

from __future__ import annotations

import numpy as np
import pytest

from app.demo.corpus import demo_corpus
from app.motion import bvh
from app.style.simulated import SimulatedAnnotator
from tests.ml_data import assert_succeeded, run_jobs

API = "/api/v1"


def _ok(r, status=200):
    assert r.status_code == status, r.text
    return r.json() if r.content and r.headers["content-type"].startswith("application/json") \
        else r


def _label_queue(client, who, annotator: SimulatedAnnotator) -> int:
    """Label items until the queue is empty, rating each item's motion; returns the count."""
    n = 0
    while True:
        r = client.get(f"{API}/labels/next", headers=who.headers)
        if r.status_code == 204:
            return n
        item = _ok(r)["item"]
        assert "alpha" not in r.text  # blind
        kind = "fragments" if item["item_type"] == "fragment" else "blends"
        text = _ok(client.get(f"{API}/{kind}/{item['item_id']}/bvh", headers=who.headers)).text
        f, w, t = annotator.rate_motion(f"{kind}{item['item_id']}", bvh.parse(text))
        _ok(client.post(f"{API}/labels", json={**item, "flow": float(f), "weight": float(w),
                                                "time": float(t), "time_spent_s": 3.0},
                        headers=who.headers), 201)
        n += 1
        assert n < 500, "the label queue never empties"


@pytest.mark.slow
def test_whole_workflow(client, admin, expert, expert2, client_user, session_factory,
                        test_settings):
    # upload three performers' takes (the client role may upload) and cut them into actions
    take_ids = []
    for item in demo_corpus(n_performers=3):
        r = client.post(
            f"{API}/takes",
            files={"file": (f"{item.performer}.bvh", item.bvh_text.encode(), "text/plain")},
            data={"performer": item.performer},
            headers=client_user.headers,
        )
        take = _ok(r, 201)
        take_ids.append(take["id"])
        for start, end, action in item.fragments:
            _ok(client.post(f"{API}/takes/{take['id']}/fragments",
                            json={"start": start, "end": end, "action": action},
                            headers=admin.headers), 201)

    # content matching
    job = _ok(client.post(f"{API}/matching", json={"n_clusters": 5}, headers=admin.headers), 202)
    assert job["kind"] == "matching.run" and job["status"] == "queued"
    assert_succeeded(run_jobs(session_factory, test_settings))
    clusters = _ok(client.get(f"{API}/clusters", headers=client_user.headers))
    assert clusters["total"] == 5
    assert sorted(len(c["actions"]) for c in clusters["items"]) == [1] * 5

    # blends of content-matched pairs
    job = _ok(client.post(f"{API}/blends/generate",
                          json={"count": 16, "alpha_min": -0.25, "alpha_max": 1.25, "seed": 7},
                          headers=admin.headers), 202)
    assert_succeeded(run_jobs(session_factory, test_settings))
    assert _ok(client.get(f"{API}/jobs/{job['id']}", headers=admin.headers))["status"] \
        == "succeeded"
    blends = _ok(client.get(f"{API}/blends?limit=500", headers=admin.headers))
    assert blends["total"] == 16

    # two experts label everything the queue hands them (items need 2 labels each)
    n1 = _label_queue(client, expert, SimulatedAnnotator(seed=1, name="e1"))
    n2 = _label_queue(client, expert2, SimulatedAnnotator(seed=2, name="e2", bias=(0.2, 0, 0)))
    unflagged = sum(not b["flagged"] for b in blends["items"])
    assert n1 >= 15 + unflagged and n2 >= 15 + unflagged
    agreement = _ok(client.get(f"{API}/labels/agreement", headers=admin.headers))
    assert agreement["factors"]["flow"]["n_items"] >= 15 + unflagged

    # train a model; it becomes active
    _ok(client.post(f"{API}/models/train", json={"kind": "krr"}, headers=admin.headers), 202)
    assert_succeeded(run_jobs(session_factory, test_settings))
    models = _ok(client.get(f"{API}/models", headers=client_user.headers))
    assert models["total"] == 1
    model = models["items"][0]
    assert model["active"] and model["kind"] == "krr" and model["cv_scores"]["mean"] >= 0
    frag_ids = clusters["items"][0]["fragment_ids"]
    curve = _ok(client.get(f"{API}/models/{model['id']}/curve",
                           params={"fragment_i": frag_ids[0], "fragment_j": frag_ids[1],
                                   "points": 11}, headers=client_user.headers))
    assert len(curve["alpha"]) == 11 and np.all(np.isfinite(curve["time"]))

    # Table 1 evaluation
    job = _ok(client.post(f"{API}/evaluations", json={"splits": 2, "test_size": 4, "seed": 0},
                          headers=admin.headers), 202)
    assert_succeeded(run_jobs(session_factory, test_settings))
    evaluations = _ok(client.get(f"{API}/evaluations", headers=client_user.headers))
    ev = _ok(client.get(f"{API}/evaluations/{evaluations['items'][0]['id']}",
                        headers=client_user.headers))
    assert ev["status"] == "succeeded" and set(ev["report"]["methods"]) == {
        "linear", "ridge", "krr", "svr"}
    chart = client.get(f"{API}/evaluations/{ev['id']}/chart.png", headers=client_user.headers)
    assert chart.status_code == 200 and chart.headers["content-type"] == "image/png"

    # style transfer of the first take, downloaded as BVH and re-read by the motion core
    created = _ok(client.post(f"{API}/transfers",
                              json={"take_id": take_ids[0],
                                    "target": {"flow": 1.5, "weight": -1.0, "time": 2.0}},
                              headers=client_user.headers), 202)
    transfer = created["transfer"]
    assert transfer["status"] == "queued" and created["job"]["kind"] == "transfers.run"
    assert client.get(f"{API}/transfers/{transfer['id']}/bvh",
                      headers=client_user.headers).status_code == 409
    assert_succeeded(run_jobs(session_factory, test_settings))
    done = _ok(client.get(f"{API}/transfers/{transfer['id']}", headers=client_user.headers))
    assert done["status"] == "succeeded" and done["report"]["snippets"]
    r = client.get(f"{API}/transfers/{transfer['id']}/bvh", headers=client_user.headers)
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/plain")
    motion = bvh.parse(r.text)
    assert motion.n_frames == done["report"]["output_frames"] and motion.n_joints == 19
    result = _ok(client.get(f"{API}/takes/{done['result_take_id']}",
                            headers=client_user.headers))
    assert result["source"] == "transfer" and result["n_frames"] == motion.n_frames
    # the result is the client's: experts (blind) and other clients do not read it
    r = client.get(f"{API}/takes/{done['result_take_id']}", headers=expert.headers)
    assert r.status_code == 403
