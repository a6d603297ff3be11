"""The Figure 1 curve's uncertainty band, through the service (demo data, both databases)."""

from __future__ import annotations

import numpy as np
import pytest
import sqlalchemy as sa

from app.services import trained_models as models_service
from app.services import training
from app.style.active import predictive_variance
from app.style.artifacts import load_artifact
from app.style.vocabulary import FACTORS
from app.tables import Blend, TrainedModel
from tests.ml_data import assert_succeeded, prepare_small, run_jobs

POINTS = 61  # alpha step 0.025


@pytest.fixture
def prepared(session, session_factory, test_settings):
    prepare_small(session, session_factory, test_settings)
    session.rollback()
    session.expire_all()
    return session


def _sd(curve) -> np.ndarray:
    return np.array([curve["uncertainty"][f]["sd"] for f in FACTORS]).T  # (points, 3)


def test_band_is_narrow_at_trained_blends_and_wide_away_from_them(prepared):
    model = prepared.scalar(sa.select(TrainedModel))
    assert model.kind == "krr"
    artifact = load_artifact(model.artifact)
    trained = {int(b) for b in artifact.label_ids}
    blends = prepared.scalars(sa.select(Blend).where(Blend.id.in_(trained))).all()
    middle = [b for b in blends if 0.2 <= b.alpha <= 0.8]
    assert len(middle) >= 3
    alpha = np.linspace(-0.25, 1.25, POINTS)
    for b in middle[:3]:
        curve = models_service.model_curve(
            prepared, model.id, b.fragment_i_id, b.fragment_j_id, points=POINTS
        )
        band = curve["uncertainty"]
        assert band["method"] == "gp_posterior" and band["width_sd"] == 2.0
        assert "Gaussian-process posterior" in curve["uncertainty_note"]
        sd = _sd(curve)
        for k, f in enumerate(FACTORS):
            mean = np.array(curve[f])
            np.testing.assert_allclose(band[f]["lower"], mean - 2 * sd[:, k], atol=1e-12)
            np.testing.assert_allclose(band[f]["upper"], mean + 2 * sd[:, k], atol=1e-12)
        # same sd as the core's posterior at this pair's z vectors (alpha 0.5)
        at_half = models_service.model_curve(
            prepared, model.id, b.fragment_i_id, b.fragment_j_id, points=3
        )
        z = _pair_z(artifact, b.fragment_i_id, b.fragment_j_id, 0.5)
        np.testing.assert_allclose(_sd(at_half)[1] ** 2, predictive_variance(artifact.model, z)[0],
                                   rtol=1e-9)
        # the model was trained on this blend (and on the pair's alpha = 0 / 1 endpoints):
        # the band there is narrower than at both ends of the range, where it has no data
        here = sd[np.argmin(np.abs(alpha - b.alpha))]
        for end in (0, POINTS - 1):
            assert np.all(sd[end] > 1.2 * here), (b.id, b.alpha, sd[end], here)


def _pair_z(artifact, i, j, a):
    from app.style.features import build_z

    idx = [artifact.fragment_index(str(i)), artifact.fragment_index(str(j))]
    return build_z(artifact.fragment_coefficients[idx], artifact.fragment_efforts[idx],
                   np.array([[0, 1]]), np.array([a]))


def test_models_without_a_variance_say_so(prepared, session_factory, test_settings):
    training.enqueue_training(prepared, kind="ridge")
    assert_succeeded(run_jobs(session_factory, test_settings, prepared))
    ridge = prepared.scalar(sa.select(TrainedModel).where(TrainedModel.kind == "ridge"))
    b = prepared.scalar(sa.select(Blend).order_by(Blend.id))
    curve = models_service.model_curve(prepared, ridge.id, b.fragment_i_id, b.fragment_j_id,
                                       points=5)
    assert curve["uncertainty"] is None
    assert curve["uncertainty_note"].startswith("a ridge model gives no predictive variance")
    assert len(curve["flow"]) == 5 and np.all(np.isfinite(curve["flow"]))
