"""Training the style models (sec. 6) from the stored labels, and the activation policy.

Training data
-------------
Each item's Effort combines its expert labels with the core's
:func:`app.style.experts.combine_labels` (``calibrate=True``: each expert's offset and scale
per factor, estimated from the items several experts rated, is removed before averaging;
hidden test-retest repeats are excluded) -- the same function the offline path
(:func:`app.style.dataset.training_arrays`) uses. An item without expert labels uses its
machine estimate, if any, and the model records how many of each it used
(``decision["label_sources"]``). Rows are the labelled blends whose two
source fragments also have an Effort, on one skeleton (the one with the most such blends):

    z = [c_i, c_j, e_i, e_j, alpha]   ->   e_blend

with ``c`` the PCA coefficients (:func:`app.style.features.fit_content_basis`, fitted on the
seed fragments) of the fragments' content features. The tuned models choose their
hyperparameters by 10-fold cross-validation inside ``fit`` and add the free endpoint rows
(alpha = 0 -> e_i, alpha = 1 -> e_j) to every training fold.

Activation
----------
With ``settings.activate_only_if_not_worse`` a new model becomes active only if it is not
worse than the active model *on the same labels*: both models' recipes (kind and constructor
parameters; the tuned models re-tune inside every training fold) are refitted on the same
folds of the current training rows (:func:`app.style.evaluation.compare_on_folds`, the folds
of the new model's CV) and the new one wins ties. Each model's stored CV error was computed
on the labels of its own time, so comparing those would reward a model for easier labels.
Without that setting every new model becomes active. The decision, its reason and the
comparison (per-factor and per-fold errors of both) are stored with the model.
"""

from __future__ import annotations

import logging
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from sqlalchemy import func, select, update
from sqlalchemy.orm import Session

from app.errors import Conflict, InvalidInput
from app.schemas.tasks import TrainPayload
from app.services.job_types import TaskContext
from app.services.jobs import enqueue_job, scoped_key
from app.services.label_queue import refresh_scores
from app.services.labels import training_labels
from app.services.matching import fragment_content
from app.style.artifacts import load_artifact, save_artifact, train_artifact
from app.style.evaluation import compare_on_folds
from app.style.experts import ExpertCalibration, combine_labels
from app.style.features import build_z, fit_content_basis
from app.style.vocabulary import MODEL_KINDS
from app.tables import Blend, Fragment, Job, Label, Take, TrainedModel

__all__ = [
    "MIN_TRAINING_ROWS",
    "TRAIN_TASK",
    "CombinedEfforts",
    "TrainingSet",
    "combined_efforts",
    "enqueue_training",
    "item_efforts",
    "train_model",
    "training_set",
]

logger = logging.getLogger(__name__)

TRAIN_TASK = "models.train"
#: Fewer labelled blends than this cannot support 10-fold-style CV meaningfully.
MIN_TRAINING_ROWS = 6
CV_FOLDS = 10
N_COMPONENTS = 3


@dataclass
class TrainingSet:
    """The labelled data of one skeleton, as arrays for the core."""

    skeleton_id: int
    fragment_ids: list[int]
    E_seed: np.ndarray  # (N, 3)
    C: np.ndarray  # (N, k)
    blend_ids: list[int]
    pairs: np.ndarray  # (n, 2) indices into fragment_ids
    alpha: np.ndarray  # (n,)
    E: np.ndarray  # (n, 3)
    label_ids: list[int]
    sources: dict[str, int] = field(default_factory=dict)
    basis: Any = None
    #: Expert labels behind each row's Effort (0: a machine estimate), (n,) int.
    row_label_counts: np.ndarray | None = None

    @property
    def Z(self) -> np.ndarray:
        return build_z(self.C, self.E_seed, self.pairs, self.alpha)


@dataclass
class CombinedEfforts:
    """Per item key: (Effort (3,), "expert" | "estimate", the label ids used), and the
    expert calibration that corrected the expert labels (None without expert labels)."""

    efforts: dict[str, tuple[np.ndarray, str, list[int]]]
    calibration: ExpertCalibration | None


def combined_efforts(session: Session) -> CombinedEfforts:
    """Every labelled item's Effort: calibrated expert labels, else its machine estimate."""
    expert: list[Label] = []
    estimate: dict[str, list] = {}
    for lab in training_labels(session, include_estimates=True):
        if lab.source == "expert" and lab.annotator_id is not None:
            expert.append(lab)
        elif lab.source == "estimate":
            estimate.setdefault(lab.item_key, []).append(lab)
    out: dict[str, tuple[np.ndarray, str, list[int]]] = {}
    for key, labs in estimate.items():
        E = np.array([[lb.flow, lb.weight, lb.time] for lb in labs], dtype=np.float64)
        out[key] = (E.mean(0), "estimate", [int(lb.id) for lb in labs])
    calibration = None
    if expert:
        items, E_items, calibration = combine_labels(
            [lb.item_key for lb in expert],
            [str(lb.annotator_id) for lb in expert],
            np.array([[lb.flow, lb.weight, lb.time] for lb in expert], dtype=np.float64),
            calibrate=True,
        )
        ids: dict[str, list[int]] = {}
        for lb in expert:
            ids.setdefault(lb.item_key, []).append(int(lb.id))
        for key, e in zip(items, E_items, strict=True):
            out[key] = (e, "expert", ids[key])
    return CombinedEfforts(out, calibration)


def item_efforts(session: Session) -> dict[str, tuple[np.ndarray, str, list[int]]]:
    """Per item key: (Effort (3,), "expert" | "estimate", the label ids used); see
    :func:`combined_efforts`."""
    return combined_efforts(session).efforts


def training_set(session: Session) -> TrainingSet:
    """Assemble the training rows; :class:`Conflict` when there are too few."""
    efforts = item_efforts(session)
    blends = session.execute(
        select(Blend.id, Blend.fragment_i_id, Blend.fragment_j_id, Blend.alpha, Take.skeleton_id)
        .join(Fragment, Fragment.id == Blend.fragment_i_id)
        .join(Take, Take.id == Fragment.take_id)
        .order_by(Blend.id)
    ).all()
    usable: dict[int, list] = {}
    for bid, fi, fj, alpha, sid in blends:
        if f"b:{bid}" in efforts and f"f:{fi}" in efforts and f"f:{fj}" in efforts:
            usable.setdefault(int(sid), []).append((int(bid), int(fi), int(fj), float(alpha)))
    if not usable:
        raise Conflict(
            "no labelled blends whose two source fragments are labelled too; "
            "label fragments and blends (or store estimates) before training"
        )
    sid, rows = max(usable.items(), key=lambda kv: (len(kv[1]), -kv[0]))
    if len(rows) < MIN_TRAINING_ROWS:
        raise Conflict(
            f"only {len(rows)} usable labelled blends on skeleton {sid}; "
            f"training needs at least {MIN_TRAINING_ROWS}"
        )
    frag_ids = sorted({f for _, fi, fj, _ in rows for f in (fi, fj)})
    seed_frags = session.scalars(
        select(Fragment)
        .join(Take, Take.id == Fragment.take_id)
        .where(Take.skeleton_id == sid, Fragment.id.in_([
            int(k[2:]) for k in efforts if k.startswith("f:")
        ]))
        .order_by(Fragment.id)
    ).all()
    # the basis uses every labelled seed of the skeleton; rows index the used ones
    all_ids = [f.id for f in seed_frags]
    pos = {fid: k for k, fid in enumerate(all_ids)}
    seqs = fragment_content(session, seed_frags)
    k = max(1, min(N_COMPONENTS, len(seqs)))
    basis = fit_content_basis(seqs, n_components=k)
    C = basis.transform(seqs)
    E_seed = np.array([efforts[f"f:{fid}"][0] for fid in all_ids])
    label_ids: list[int] = []
    sources: Counter = Counter()
    for key in [f"b:{r[0]}" for r in rows] + [f"f:{fid}" for fid in frag_ids]:
        _, src, ids = efforts[key]
        label_ids.extend(ids)
        sources[src] += 1
    return TrainingSet(
        skeleton_id=sid,
        fragment_ids=all_ids,
        E_seed=E_seed,
        C=C,
        blend_ids=[r[0] for r in rows],
        pairs=np.array([[pos[r[1]], pos[r[2]]] for r in rows], dtype=np.int64),
        alpha=np.array([r[3] for r in rows]),
        E=np.array([efforts[f"b:{r[0]}"][0] for r in rows]),
        label_ids=sorted(set(label_ids)),
        sources=dict(sources),
        basis=basis,
        row_label_counts=np.array([
            len(efforts[f"b:{r[0]}"][2]) if efforts[f"b:{r[0]}"][1] == "expert" else 0
            for r in rows
        ], dtype=np.int64),
    )


def enqueue_training(
    session: Session,
    *,
    kind: str = "krr",
    created_by_id: int | None = None,
    idempotency_key: str | None = None,
    check_data: bool = True,
    model_params: dict | None = None,
) -> Job:
    """Queue a training run (commits); 409 when the labels cannot support one yet.

    ``model_params`` overrides the tuned model's constructor parameters (grids, ``prior``,
    ``endpoints``; see :func:`app.style.models.make_model`).
    """
    if kind not in MODEL_KINDS:
        raise InvalidInput(f"kind must be one of {', '.join(MODEL_KINDS)}, got {kind!r}")
    if check_data:
        _check_enough_labels(session)
    job = enqueue_job(
        session, TRAIN_TASK,
        TrainPayload.build(kind=kind, model_params=model_params or None), priority=2,
        idempotency_key=scoped_key(TRAIN_TASK, created_by_id, idempotency_key),
        created_by_id=created_by_id,
    )
    session.commit()
    return job


def _check_enough_labels(session: Session) -> None:
    n = session.scalar(
        select(func.count(func.distinct(Label.item_key))).where(
            Label.blend_id.is_not(None), Label.is_repeat.is_(False)
        )
    ) or 0
    if n < MIN_TRAINING_ROWS:
        raise Conflict(
            f"only {n} blends are labelled; training needs at least {MIN_TRAINING_ROWS}"
        )


def _compare(current: TrainedModel, artifact, data: TrainingSet) -> dict:
    """Both models' recipes on the same folds of the current rows (see the module notes)."""
    previous = load_artifact(current.artifact)
    return compare_on_folds(
        data.Z, data.E, {"new": artifact.model, "active": previous.model},
        cv=min(CV_FOLDS, len(data.E)), seed=0,
    )


def _decide(
    session: Session, row: TrainedModel, artifact, data: TrainingSet,
    activate_only_if_not_worse: bool,
) -> dict:
    current = session.scalar(
        select(TrainedModel)
        .where(TrainedModel.active.is_(True), TrainedModel.id != row.id)
        .order_by(TrainedModel.id.desc())
        .with_for_update()
    )
    new_mean = float(row.cv_scores["mean"])
    decision: dict[str, Any] = {
        "policy": "activate_only_if_not_worse" if activate_only_if_not_worse else "always",
        "cv_mean": new_mean,
        "previous_model_id": current.id if current is not None else None,
        "previous_cv_mean": float(current.cv_scores["mean"]) if current is not None else None,
    }
    if current is None:
        activate, reason = True, "no model was active"
    elif not activate_only_if_not_worse:
        activate, reason = True, "the policy activates every new model"
    else:
        comparison = _compare(current, artifact, data)
        comparison["models"] = {"new": row.id, "active": current.id}
        decision["comparison"] = comparison
        new = comparison["scores"]["new"]["mean"]
        old = comparison["scores"]["active"]["mean"]
        same = (
            f"on the same {comparison['n_rows']} labelled blends and "
            f"{comparison['cv']} folds"
        )
        if new <= old:
            activate, reason = True, (
                f"CV error {new:.4f} is not worse than model {current.id}'s {old:.4f} {same}"
            )
        else:
            activate, reason = False, (
                f"CV error {new:.4f} is worse than active model {current.id}'s {old:.4f} "
                f"{same}; model {current.id} stays active"
            )
    decision.update(activated=activate, reason=reason)
    if activate:
        session.execute(
            update(TrainedModel).where(TrainedModel.id != row.id).values(active=False)
        )
    row.active = activate
    return decision


def train_model(ctx: TaskContext, payload: TrainPayload) -> dict:
    """Task ``models.train``: fit, score, store the artefact, decide activation.

    Idempotent: a re-run of the same job rewrites the model row it created.
    """
    session = ctx.session
    kind = payload.kind
    model_params = dict(payload.model_params or {})
    ctx.progress(0.05, "assembling training data")
    data = training_set(session)
    Z, E = data.Z, data.E
    ctx.check_cancelled()
    ctx.progress(0.2, f"fitting {kind} on {len(Z)} blends")
    artifact = train_artifact(
        Z,
        E,
        data.blend_ids,
        kind=kind,
        basis=data.basis,
        fragment_ids=data.fragment_ids,
        C=data.C,
        E_seed=data.E_seed,
        cv=min(CV_FOLDS, len(Z)),
        seed=0,
        settings={"skeleton_id": data.skeleton_id, "label_sources": data.sources},
        **({} if kind == "linear" else {"endpoints": True, **model_params}),
    )
    ctx.check_cancelled()
    scores = artifact.cv_scores
    row = session.scalar(select(TrainedModel).where(TrainedModel.job_id == ctx.job_id))
    if row is None:
        version = (
            session.scalar(
                select(func.max(TrainedModel.version)).where(TrainedModel.kind == kind)
            )
            or 0
        ) + 1
        row = TrainedModel(kind=kind, version=version, job_id=ctx.job_id, active=False)
        session.add(row)
    seed_take = session.get(Take, session.get(Fragment, data.fragment_ids[0]).take_id)
    row.hyperparameters = dict(
        artifact.hyperparameters,
        n_components=data.C.shape[1],
        skeleton_id=data.skeleton_id,
        fps=float(seed_take.fps),
    )
    row.training_label_ids = data.label_ids
    row.n_labels = len(data.label_ids)
    row.cv_scores = scores
    row.artifact = save_artifact(artifact)
    row.library_versions = artifact.versions
    session.flush()
    decision = _decide(
        session, row, artifact, data, bool(ctx.settings.activate_only_if_not_worse)
    )
    decision["label_sources"] = data.sources
    decision["n_rows"] = int(len(Z))
    row.decision = decision
    session.flush()
    if decision["activated"]:  # the labelling queue orders items by this model's variance
        refresh_scores(session)
    logger.info("model %s (%s v%s): %s", row.id, kind, row.version, decision["reason"])
    return {"model_id": row.id, "activated": decision["activated"], "cv_scores": scores}
