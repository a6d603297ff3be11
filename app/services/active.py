"""Active learning in the service: plan the blends whose labels the active model needs most.

The uncertainty is the active model's own when it is kernel ridge (its GP posterior,
:mod:`app.style.active`); for another kind a kernel ridge model is fitted on the same
training rows (:func:`app.services.training.training_set`) to rank the candidates. The
candidates are the content-matched pairs whose two fragments the model knows (their PCA
coefficients and Effort are in its artefact), each at ``ACTIVE_ALPHAS`` alphas evenly over
the requested range; :func:`app.style.active.propose_candidates` picks them greedily,
conditioning the posterior on each pick.
"""

from __future__ import annotations

import numpy as np
from sqlalchemy.orm import Session

from app.errors import Conflict
from app.services.models import active_model, load_model_artifact
from app.style.active import propose_candidates
from app.style.models import TunedKernelRidge, make_model

__all__ = ["ACTIVE_ALPHAS", "plan_active_blends"]

#: Alpha samples per candidate pair.
ACTIVE_ALPHAS = 16


def _krr_of(session: Session, artifact) -> TunedKernelRidge:
    if isinstance(artifact.model, TunedKernelRidge):
        return artifact.model
    from app.services.training import CV_FOLDS, training_set

    data = training_set(session)
    return make_model("krr", cv=min(CV_FOLDS, len(data.E)), random_state=0).fit(data.Z, data.E)


def plan_active_blends(
    session: Session,
    pairs: list[tuple[int, int]],
    count: int,
    alpha_min: float,
    alpha_max: float,
    decimals: int,
) -> tuple[list[tuple[int, int, float]], int]:
    """``([(i, j, alpha), ...], model id)``: up to ``count`` blends by posterior variance.

    Raises :class:`Conflict` without an active model, or when it knows none of the pairs.
    """
    row = active_model(session)
    artifact = load_model_artifact(row)
    index = {int(f): k for k, f in enumerate(artifact.fragment_ids)}
    E = artifact.fragment_efforts
    known = [(i, j) for i, j in pairs if i in index and j in index
             and np.isfinite(E[index[i]]).all() and np.isfinite(E[index[j]]).all()]
    if not known:
        raise Conflict(
            f"model {row.id} knows none of the content-matched pairs; train it again or "
            "plan with strategy 'random'"
        )
    picks = propose_candidates(
        _krr_of(session, artifact), artifact.fragment_coefficients, np.nan_to_num(E),
        np.array([[index[i], index[j]] for i, j in known], dtype=np.int64),
        n=min(count, len(known) * ACTIVE_ALPHAS), n_alpha=ACTIVE_ALPHAS,
        alpha_range=(alpha_min, alpha_max),
    )
    ids = [int(f) for f in artifact.fragment_ids]
    plan, seen = [], set()
    for p in picks:
        item = (ids[p.i], ids[p.j], round(float(p.alpha), decimals))
        if item not in seen:
            seen.add(item)
            plan.append(item)
    return plan, int(row.id)
