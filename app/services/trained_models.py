"""Trained models: list, inspect, activate, and the Figure 1 curve of a fragment pair."""

from __future__ import annotations

import numpy as np
from sqlalchemy import func, select, update
from sqlalchemy.orm import Session

from app.errors import Conflict, InvalidInput, NotFound
from app.services.blends import check_blendable
from app.services.estimates import estimate_items
from app.services.label_queue import refresh_scores
from app.services.matching import fragment_content
from app.services.training import item_efforts
from app.style.active import has_predictive_variance, uncertainty_band
from app.style.artifacts import StyleModelArtifact, load_artifact
from app.style.features import build_z
from app.style.vocabulary import ALPHA_RANGE, FACTORS
from app.tables import Fragment, Take, TrainedModel

__all__ = [
    "MAX_CURVE_POINTS",
    "activate_model",
    "active_model",
    "get_model",
    "list_models",
    "load_model_artifact",
    "model_skeleton_id",
    "model_curve",
]

MAX_CURVE_POINTS = 1001
#: Half-width of the Figure 1 uncertainty band, in posterior standard deviations.
BAND_WIDTH_SD = 2.0


def get_model(session: Session, model_id: int) -> TrainedModel:
    row = session.get(TrainedModel, model_id)
    if row is None:
        raise NotFound(f"model {model_id} not found")
    return row


def list_models(
    session: Session,
    *,
    kind: str | None = None,
    active: bool | None = None,
    limit: int = 50,
    offset: int = 0,
) -> tuple[list[TrainedModel], int]:
    """Models newest first, optionally filtered by kind and active flag."""
    conditions = []
    if kind is not None:
        conditions.append(TrainedModel.kind == kind)
    if active is not None:
        conditions.append(TrainedModel.active.is_(active))
    total = session.scalar(select(func.count()).select_from(TrainedModel).where(*conditions))
    items = session.scalars(
        select(TrainedModel)
        .where(*conditions)
        .order_by(TrainedModel.id.desc())
        .limit(limit)
        .offset(offset)
    ).all()
    return list(items), int(total or 0)


def active_model(session: Session) -> TrainedModel:
    """The active model; :class:`Conflict` when none is (train one first)."""
    row = session.scalar(
        select(TrainedModel).where(TrainedModel.active.is_(True)).order_by(TrainedModel.id.desc())
    )
    if row is None:
        any_model = session.scalar(select(func.count()).select_from(TrainedModel)) or 0
        if any_model:
            raise Conflict("no model is active; activate one with POST /models/{id}/activate")
        raise Conflict("no style model has been trained yet; train one with POST /models/train")
    return row


def activate_model(session: Session, model_id: int) -> TrainedModel:
    """Make ``model_id`` the only active model (a manual override of the policy); commits."""
    row = get_model(session, model_id)
    session.execute(update(TrainedModel).where(TrainedModel.id != row.id).values(active=False))
    row.active = True
    decision = dict(row.decision or {})
    decision.update(activated=True, reason="activated manually")
    row.decision = decision
    session.flush()
    refresh_scores(session)  # the labelling queue orders items by the active model's variance
    session.commit()
    session.refresh(row)
    return row


def load_model_artifact(row: TrainedModel) -> StyleModelArtifact:
    """The stored artefact of a model row (fitted model, content basis, seed fragments)."""
    return load_artifact(row.artifact)


def model_skeleton_id(artifact: StyleModelArtifact) -> int:
    """The skeleton the model's seed fragments (and so its inputs) are on."""
    return int(artifact.settings["skeleton_id"])


def fragment_effort(session: Session, fragment_ids: list[int]) -> np.ndarray:
    """Effort (n, 3) of fragments: their labels (expert mean, else estimate), else estimated."""
    efforts = item_efforts(session)
    out = np.zeros((len(fragment_ids), 3))
    missing = []
    for k, fid in enumerate(fragment_ids):
        got = efforts.get(f"f:{fid}")
        if got is None:
            missing.append(k)
        else:
            out[k] = got[0]
    if missing:
        out[missing] = estimate_items(session, [("fragment", fragment_ids[k]) for k in missing])
    return out


def model_curve(
    session: Session, model_id: int, fragment_i: int, fragment_j: int, points: int = 31
) -> dict:
    """Predicted Effort of the blend of two fragments for alpha in ``ALPHA_RANGE`` (Figure 1).

    With a kernel ridge model the answer also carries ``uncertainty``: per factor the
    posterior standard deviation of the predicted Effort (the model's own GP posterior,
    :func:`app.style.active.predictive_variance`) and the band mean +- ``BAND_WIDTH_SD``
    sd. Other kinds give no predictive variance: ``uncertainty`` is None and
    ``uncertainty_note`` says so.

    Raises :class:`NotFound` for unknown ids, :class:`Conflict` for fragments on different
    skeletons or on another skeleton than the model's, :class:`InvalidInput` for ``points``
    outside 2..1001.
    """
    if not 2 <= points <= MAX_CURVE_POINTS:
        raise InvalidInput(f"points must be in 2..{MAX_CURVE_POINTS}, got {points}")
    row = get_model(session, model_id)
    check_blendable(session, fragment_i, fragment_j)
    artifact = load_model_artifact(row)
    sid = session.scalar(
        select(Take.skeleton_id).join(Fragment, Fragment.take_id == Take.id).where(
            Fragment.id == fragment_i
        )
    )
    if int(sid) != model_skeleton_id(artifact):
        raise Conflict(
            f"model {model_id} was trained on skeleton {model_skeleton_id(artifact)}, "
            f"fragments {fragment_i} and {fragment_j} are on skeleton {sid}"
        )
    alpha = np.linspace(*ALPHA_RANGE, points)
    known = set(artifact.fragment_ids)
    pair = np.tile(np.array([[0, 1]], dtype=np.int64), (points, 1))
    if str(fragment_i) in known and str(fragment_j) in known:
        pred = artifact.predict_pair(str(fragment_i), str(fragment_j), alpha)  # checks labels
        idx = [artifact.fragment_index(str(fragment_i)), artifact.fragment_index(str(fragment_j))]
        Z = build_z(artifact.fragment_coefficients[idx], artifact.fragment_efforts[idx], pair,
                    alpha)  # fmt: skip
    else:  # fragments the model was not trained with: coefficients and Effort from the DB
        frags = [session.get(Fragment, fragment_i), session.get(Fragment, fragment_j)]
        C = artifact.basis.transform(fragment_content(session, frags))
        E = fragment_effort(session, [fragment_i, fragment_j])
        Z = build_z(C, E, pair, alpha)
        pred = artifact.predict_z(Z)
    out: dict = {"alpha": [round(float(a), 6) for a in alpha]}
    for k, f in enumerate(FACTORS):
        out[f] = [float(v) for v in pred[:, k]]
    out.update(_curve_uncertainty(artifact, Z))
    return out


def _curve_uncertainty(artifact: StyleModelArtifact, Z: np.ndarray) -> dict:
    """``uncertainty`` (band per factor, or None) and ``uncertainty_note`` of a curve."""
    if not has_predictive_variance(artifact.model):
        return {
            "uncertainty": None,
            "uncertainty_note": f"a {artifact.kind} model gives no predictive variance, so no "
            "uncertainty band is drawn; kernel ridge (krr) models give one",
        }
    band = uncertainty_band(artifact.model, Z, width_sd=BAND_WIDTH_SD)
    return {
        "uncertainty": {
            "method": "gp_posterior",
            "width_sd": BAND_WIDTH_SD,
            **{
                f: {key: [float(v) for v in band[key][:, k]] for key in ("sd", "lower", "upper")}
                for k, f in enumerate(FACTORS)
            },
        },
        "uncertainty_note": f"band: predicted Effort +- {BAND_WIDTH_SD:g} standard deviations "
        "of the kernel ridge model's Gaussian-process posterior (the uncertainty of the "
        "predicted rating, not the spread of single ratings)",
    }
