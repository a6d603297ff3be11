"""Models: train (job), list/read (any role), activate (admin), the Figure 1 curve."""

from __future__ import annotations

import numpy as np
import pytest
import sqlalchemy as sa

from app.tables import Fragment, Job, TrainedModel
from tests.ml_data import assert_succeeded, count, prepare_small, run_jobs, seed_small

MODEL_KEYS = {"id", "kind", "version", "hyperparameters", "cv_scores", "n_labels", "active",
              "decision", "created_at"}


@pytest.fixture
def prepared(session, session_factory, test_settings):
    prepare_small(session, session_factory, test_settings)
    session.rollback()
    return session


def test_train_list_read_activate(client, admin, client_user, expert, prepared, session_factory,
                                  test_settings):
    r = client.post("/api/v1/models/train", json={"kind": "ridge"},
                    headers={**admin.headers, "Idempotency-Key": "t1"})
    assert r.status_code == 202 and r.json()["kind"] == "models.train"
    again = client.post("/api/v1/models/train", json={"kind": "ridge"},
                        headers={**admin.headers, "Idempotency-Key": "t1"})
    assert again.json()["id"] == r.json()["id"]
    assert_succeeded(run_jobs(session_factory, test_settings, prepared))
    listed = client.get("/api/v1/models", headers=client_user.headers).json()
    assert listed["total"] == 2
    assert client.get("/api/v1/models", headers=expert.headers).status_code == 403
    assert all(set(m) == MODEL_KEYS for m in listed["items"])
    assert [m["kind"] for m in listed["items"]] == ["ridge", "krr"]  # newest first
    ridge = listed["items"][0]
    assert ridge["decision"]["activated"] in (True, False) and ridge["decision"]["reason"]
    only_ridge = client.get("/api/v1/models?kind=ridge", headers=client_user.headers).json()
    assert only_ridge["total"] == 1
    one = client.get(f"/api/v1/models/{ridge['id']}", headers=client_user.headers).json()
    assert one == ridge
    r = client.post(f"/api/v1/models/{ridge['id']}/activate", headers=admin.headers)
    assert r.status_code == 200 and r.json()["active"] is True
    assert r.json()["decision"]["reason"] == "activated manually"
    active = client.get("/api/v1/models?active=true", headers=client_user.headers).json()
    assert [m["id"] for m in active["items"]] == [ridge["id"]]
    a, b = prepared.scalars(
        sa.select(Fragment.id).where(Fragment.action == "bow").order_by(Fragment.id).limit(2)
    ).all()
    curve = client.get(f"/api/v1/models/{ridge['id']}/curve", headers=client_user.headers,
                       params={"fragment_i": a, "fragment_j": b, "points": 5}).json()
    assert curve["uncertainty"] is None and len(curve["flow"]) == 5
    assert curve["uncertainty_note"].startswith("a ridge model gives no predictive variance")
    r = client.post(f"/api/v1/models/{ridge['id']}/activate", headers=client_user.headers)
    assert r.status_code == 403
    assert client.post("/api/v1/models/999999/activate", headers=admin.headers).status_code \
        == 404
    assert client.get("/api/v1/models/999999", headers=client_user.headers).status_code == 404


def test_curve(client, client_user, prepared):
    model = prepared.scalar(sa.select(TrainedModel))
    a, b = prepared.scalars(
        sa.select(Fragment.id).where(Fragment.action == "bow").order_by(Fragment.id).limit(2)
    ).all()
    url = f"/api/v1/models/{model.id}/curve"
    r = client.get(url, params={"fragment_i": a, "fragment_j": b}, headers=client_user.headers)
    assert r.status_code == 200
    body = r.json()
    assert set(body) == {"alpha", "flow", "weight", "time", "uncertainty", "uncertainty_note"}
    assert len(body["alpha"]) == 31 and body["alpha"][0] == -0.25 and body["alpha"][-1] == 1.25
    # the demo's first model is kernel ridge: a band of +-2 posterior sd per factor
    band = body["uncertainty"]
    assert model.kind == "krr" and set(band) == {"method", "width_sd", "flow", "weight", "time"}
    assert band["method"] == "gp_posterior" and band["width_sd"] == 2.0
    for f in ("flow", "weight", "time"):
        assert set(band[f]) == {"sd", "lower", "upper"}
        sd, lo, hi = (np.array(band[f][k]) for k in ("sd", "lower", "upper"))
        assert sd.shape == (31,) and np.all(sd > 0)
        np.testing.assert_allclose(hi - lo, 4 * sd, atol=1e-9)
        np.testing.assert_allclose((hi + lo) / 2, body[f], atol=1e-9)
        # widest outside the blends' range, where there are no rated blends of this pair
        assert max(sd[0], sd[-1]) > sd[10:21].min()
    assert body["uncertainty_note"].startswith("band: predicted Effort +- 2 standard deviations")
    for params, status in [
        ({"fragment_i": a}, 422),
        ({"fragment_i": a, "fragment_j": b, "points": 1}, 422),
        ({"fragment_i": a, "fragment_j": b, "points": 5000}, 422),
        ({"fragment_i": a, "fragment_j": 999999}, 404),
        ({"fragment_i": "x", "fragment_j": b}, 422),
    ]:
        assert client.get(url, params=params, headers=client_user.headers).status_code == status
    r = client.get("/api/v1/models/999999/curve", params={"fragment_i": a, "fragment_j": b},
                   headers=client_user.headers)
    assert r.status_code == 404


def test_train_validation_and_roles(client, admin, expert, session):
    seed_small(session, n_performers=1)
    r = client.post("/api/v1/models/train", json={"kind": "forest"}, headers=admin.headers)
    assert r.status_code == 422 and r.json()["code"] == "validation_error"
    r = client.post("/api/v1/models/train", json={"kind": "krr"}, headers=admin.headers)
    assert r.status_code == 409 and "training needs at least" in r.json()["detail"]
    assert client.post("/api/v1/models/train", json={}, headers=expert.headers).status_code \
        == 403
    assert client.get("/api/v1/models").status_code == 401
    assert count(session, Job) == 0 and count(session, TrainedModel) == 0
