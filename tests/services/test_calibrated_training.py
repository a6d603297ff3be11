"""Experts who use the scale differently, through the labelling and training services.

Three simulated experts (:class:`app.style.simulated.SimulatedAnnotator`, noise 0.3) rate the
fragments and blends of the small demo set with :func:`app.services.labels.submit_label`
(every fragment and a third of the blends by all three, the rest by one each); the
rows come from :func:`app.services.training.training_set` and kernel ridge (with endpoints,
as the service trains it) is scored on held-out blends against the noise-free rating. A
biased panel (bias +-0.8, gains 0.7 and 1/0.7: the panel as a whole keeps the scale, which is
what the calibration assumes) must come within 15 % of the unbiased panel's test MSE.
"""

from __future__ import annotations

import numpy as np
import pytest
import sqlalchemy as sa

from app.services import labels as labels_service
from app.services import training
from app.services.motion_views import load_item_motion
from app.services.training import combined_efforts, training_set
from app.style.effort import motion_descriptors
from app.style.evaluation import random_splits
from app.style.experts import combine_labels
from app.style.models import make_model
from app.style.simulated import SimulatedAnnotator, simulated_effort
from app.style.vocabulary import FACTORS
from app.tables import Blend, Fragment, Label, LabelEvent, User
from tests.factories import UserFactory
from tests.ml_data import prepare_small

UNBIASED = [SimulatedAnnotator(seed=s) for s in (1, 2, 3)]
BIASED = [
    SimulatedAnnotator(seed=1, bias=(0.8, -0.8, 0.8), gain=0.7),
    SimulatedAnnotator(seed=2, bias=(-0.8, 0.8, -0.8), gain=1 / 0.7),
    SimulatedAnnotator(seed=3),
]


@pytest.fixture
def prepared(session, session_factory, test_settings):
    prepare_small(session, session_factory, test_settings)
    session.rollback()
    session.expire_all()
    return session


def _items(session) -> list[tuple[str, int]]:
    frags = session.scalars(sa.select(Fragment.id).order_by(Fragment.id)).all()
    blends = session.scalars(sa.select(Blend.id).order_by(Blend.id)).all()
    return [("fragment", int(f)) for f in frags] + [("blend", int(b)) for b in blends]


def _label_with(session, panel, name: str) -> tuple[dict[int, np.ndarray], list[User]]:
    """Items rated as a queue shares them out: fragments and every third blend by the whole
    panel, the other blends by one expert in turn. The noise-free blend ratings and users."""
    truth: dict[int, np.ndarray] = {}
    experts = [UserFactory(role="expert", name=f"{name}{k}") for k in range(len(panel))]
    session.commit()
    for k, (item_type, item_id) in enumerate(_items(session)):
        d = motion_descriptors(load_item_motion(session, item_type, item_id))
        raters = list(zip(experts, panel, strict=True))
        if item_type == "blend":
            truth[item_id] = simulated_effort(d)[0]
            if k % 3:
                raters = [raters[k % len(raters)]]
        for user, annotator in raters:
            e = annotator.rate_descriptors(f"{item_type}:{item_id}", d)
            labels_service.submit_label(session, user, item_type, item_id,
                                        dict(zip(FACTORS, map(float, e), strict=True)))
    return truth, experts


def _test_mse(session, truth) -> float:
    data = training_set(session)
    Z = data.Z
    T = np.array([truth[b] for b in data.blend_ids])
    errs = []
    for tr, te in random_splits(len(Z), n_splits=4, test_size=8, seed=0):
        model = make_model("krr", cv=5, random_state=0, endpoints=True).fit(Z[tr], data.E[tr])
        errs.append(((model.predict(Z[te]) - T[te]) ** 2).mean())
    return float(np.mean(errs))


def _forget_experts(session) -> None:
    session.execute(sa.delete(LabelEvent))
    session.execute(sa.delete(Label).where(Label.source == "expert"))
    session.commit()


def test_biased_panel_trains_as_well_as_an_unbiased_one(prepared, monkeypatch):
    truth, _ = _label_with(prepared, UNBIASED, "plain")
    unbiased = _test_mse(prepared, truth)
    _forget_experts(prepared)
    again, users = _label_with(prepared, BIASED, "biased")
    assert set(again) == set(truth)
    biased = _test_mse(prepared, truth)
    with monkeypatch.context() as m:  # what plain averaging of the same labels would give
        m.setattr(training, "combine_labels",
                  lambda *a, calibrate, **k: combine_labels(*a, calibrate=False, **k))
        averaged = _test_mse(prepared, truth)
    print(f"test MSE: unbiased panel {unbiased:.4f}, biased panel {biased:.4f} "
          f"(averaged without calibration {averaged:.4f})")
    assert biased < averaged
    assert biased <= 1.15 * unbiased, (biased, unbiased)

    cal = combined_efforts(prepared).calibration
    assert cal is not None and len(cal.annotators) == 3
    first, second, _ = (cal.annotators.index(str(u.id)) for u in users)
    # the offsets' signs and the two gains are found (clipping blurs the exact values)
    assert np.sign(cal.offset[first]).tolist() == [1.0, -1.0, 1.0]
    assert np.sign(cal.offset[second]).tolist() == [-1.0, 1.0, -1.0]
    assert (cal.scale[first] < 0.9).all() and (cal.scale[second] > 1.1).all()
