"""Active learning in the service: plan the blends whose labels the active model needs most.

The uncertainty is the active model's own when it is kernel ridge (its GP posterior,
:mod:`app.style.active`); for another kind a kernel ridge model is fitted on the same
training rows (:func:`app.services.training.training_set`) to rank the candidates. The
candidates are the content-matched pairs whose two fragments the model knows (their PCA
coefficients and Effort are in its artefact), each at ``ACTIVE_ALPHAS`` alphas evenly over
the requested range; :func:`app.style.active.propose_candidates` picks them greedily by the
same information criterion the labelling queue's scores use
(``app.services.label_queue.SCORE_CRITERION``: the expected reduction of the mean posterior
variance over the candidate grid), conditioning the posterior on each pick, and
:func:`app.style.blend_plan.plan_blends` (the planner of the random strategy and of the
dataset folder) turns the picks into the plan.
"""

from __future__ import annotations

import numpy as np
from sqlalchemy.orm import Session

from app.errors import Conflict
from app.services import label_queue
from app.services.trained_models import active_model, load_model_artifact
from app.style.active import propose_candidates
from app.style.blend_plan import BlendPlan, plan_blends
from app.style.kernel_ridge import TunedKernelRidge
from app.style.models import make_model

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
    *,
    lengths=None,
) -> tuple[BlendPlan, int]:
    """``(plan, model id)``: up to ``count`` blends by the information criterion.

    The greedy picks are the ranked draws of :func:`app.style.blend_plan.plan_blends`, so
    the random strategy's rules hold here too: alpha rounded to 1e-3, a pick whose blend
    would be shorter than ``MIN_BLEND_FRAMES`` (``lengths``: (P, 2) frames of each pair's
    fragments) or that repeats an earlier one gives way to the next pick.

    Raises :class:`Conflict` without an active model, or when it knows none of the pairs.
    """
    row = active_model(session)
    artifact = load_model_artifact(row)
    index = {int(f): k for k, f in enumerate(artifact.fragment_ids)}
    E = artifact.fragment_efforts
    known = [k for k, (i, j) in enumerate(pairs) if i in index and j in index
             and np.isfinite(E[index[i]]).all() and np.isfinite(E[index[j]]).all()]
    if not known:
        raise Conflict(
            f"model {row.id} knows none of the content-matched pairs; train it again or "
            "plan with strategy 'random'"
        )
    model = _krr_of(session, artifact)
    rows = np.array([[index[pairs[k][0]], index[pairs[k][1]]] for k in known], dtype=np.int64)
    grid = len(known) * ACTIVE_ALPHAS
    at = {(int(a), int(b)): k for k, (a, b) in zip(known, rows.tolist(), strict=True)}

    def propose(n: int) -> tuple[np.ndarray, np.ndarray]:
        picks = propose_candidates(
            model, artifact.fragment_coefficients, np.nan_to_num(E), rows,
            n=min(n, grid), n_alpha=ACTIVE_ALPHAS, alpha_range=(alpha_min, alpha_max),
            criterion=label_queue.SCORE_CRITERION,
        )
        return (np.array([at[p.i, p.j] for p in picks], dtype=np.int64),
                np.array([p.alpha for p in picks], dtype=np.float64))

    plan = plan_blends(pairs, count, alpha_min, alpha_max, lengths=lengths, propose=propose)
    return plan, int(row.id)
