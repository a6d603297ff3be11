"""Evaluations: the Table 1 protocol on the stored labels (sec. 8).

The data are the training rows of :func:`app.services.training.training_set` (labelled
blends whose sources are labelled). Every method (linear baseline, ridge, kernel ridge, SVR)
is fitted on the training rows of each random split and scored by the per-factor MSE on its
test rows (:mod:`app.style.evaluation`). The report, its Markdown table and a bar chart PNG
are stored on the evaluation row.

Large evaluations (more than ``CHUNK_SPLITS`` splits) run as child jobs
(``evaluations.run_splits``), each scoring a slice of the same seeded split list on the rows
the parent read (passed in the payload, so labels submitted meanwhile change nothing); the
parent assembles the report in the layout of :func:`app.style.evaluation.evaluate_protocol`.

Every report carries the headroom analysis (:mod:`app.style.headroom`): the noise floor from
the experts' hidden test-retest repeats (each (first rating, repeat) pair of one expert, both
corrected by that expert's calibration as training corrects labels; "unknown" with fewer than
``MIN_REPEAT_PAIRS`` pairs), the share linear interpolation explains, each model's share of
the headroom above the floor and a Wilcoxon signed-rank test over the splits.
"""

from __future__ import annotations

import logging
import time
from typing import Any

import numpy as np
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from app.errors import Conflict, InvalidInput, NotFound
from app.schemas.tasks import EvaluationPayload, EvaluationSplitsPayload
from app.services.job_types import WAIT_FOR_CHILDREN, TaskContext
from app.services.jobs import enqueue_job, find_job_result_row, scoped_key, status_from_job
from app.services.training import CV_FOLDS, TrainingSet, combined_efforts, training_set
from app.style import evaluation as protocol
from app.style.headroom import noise_floor
from app.style.models import MODEL_LABELS
from app.style.plots import table1_png
from app.style.vocabulary import FACTORS, MODEL_KINDS
from app.tables import Evaluation, Job, Label

__all__ = [
    "CHUNK_SPLITS",
    "EVALUATION_TASK",
    "SPLITS_TASK",
    "create_evaluation",
    "enqueue_evaluation",
    "evaluation_chart",
    "get_evaluation",
    "list_evaluations",
    "run_evaluation",
    "run_evaluation_splits",
]

logger = logging.getLogger(__name__)

EVALUATION_TASK = "evaluations.run"
SPLITS_TASK = "evaluations.run_splits"
CHUNK_SPLITS = 50


def _settings(payload: EvaluationPayload, n: int) -> dict[str, Any]:
    test_size = payload.test_size
    if not 1 <= test_size <= n - 2:
        raise Conflict(
            f"test_size {test_size} leaves no room for training on {n} labelled blends "
            f"(need 1 <= test_size <= {n - 2})"
        )
    cv = min(CV_FOLDS, n - test_size)
    if cv < 2:
        raise Conflict(f"{n} labelled blends are too few for test_size {test_size}")
    return {
        "splits": payload.splits,
        "test_size": test_size,
        "seed": payload.seed,
        "cv": cv,
        "methods": list(MODEL_KINDS),
        "model_params": {k: ({} if k == "linear" else {"endpoints": True}) for k in MODEL_KINDS},
    }


def create_evaluation(
    session: Session,
    *,
    splits: int,
    test_size: int,
    seed: int = 0,
    created_by_id: int | None = None,
    idempotency_key: str | None = None,
) -> tuple[Evaluation, Job]:
    """Insert the evaluation row and its job in one transaction; returns both.

    Raises :class:`Conflict` when the labelled data cannot support the protocol.
    """
    if splits < 1:
        raise InvalidInput(f"splits must be >= 1, got {splits}")
    idempotency_key = scoped_key(EVALUATION_TASK, created_by_id, idempotency_key)
    earlier = find_job_result_row(session, idempotency_key, Evaluation)
    if earlier is not None:
        return earlier
    data = training_set(session)
    draft = EvaluationPayload.build(
        evaluation_id=0, splits=splits, test_size=test_size, seed=seed
    )
    settings = _settings(draft, len(data.E))
    row = Evaluation(settings=settings, status="queued", created_by_id=created_by_id)
    session.add(row)
    session.flush()
    job = enqueue_job(
        session,
        EVALUATION_TASK,
        draft.model_copy(update={"evaluation_id": row.id}),
        priority=1,
        idempotency_key=idempotency_key,
        created_by_id=created_by_id,
    )
    row.job_id = job.id
    session.commit()
    return row, job


def enqueue_evaluation(
    session: Session,
    *,
    splits: int,
    test_size: int,
    seed: int = 0,
    created_by_id: int | None = None,
    idempotency_key: str | None = None,
) -> Job:
    """:func:`create_evaluation`, returning only the job (what ``POST /evaluations`` answers)."""
    return create_evaluation(
        session, splits=splits, test_size=test_size, seed=seed, created_by_id=created_by_id,
        idempotency_key=idempotency_key,
    )[1]


def _get_row(ctx: TaskContext, evaluation_id: int) -> Evaluation:
    row = ctx.session.get(Evaluation, evaluation_id)
    if row is None:
        raise NotFound(f"evaluation {evaluation_id} not found")
    return row


def run_evaluation_splits(ctx: TaskContext, payload: EvaluationSplitsPayload) -> dict:
    """Child task: score splits ``payload.range = (s0, s1)`` of the seeded split list.

    The parent passes the data (``Z``, ``E``) and settings, so every child scores the same
    rows even if labels change while the evaluation runs.
    """
    Z = np.asarray(payload.Z, dtype=np.float64)
    E = np.asarray(payload.E, dtype=np.float64)
    st = payload.settings
    s0, s1 = payload.range
    splits = protocol.random_splits(len(E), st["splits"], st["test_size"], st["seed"])[s0:s1]
    params = {
        k: (dict(p, cv=st["cv"], random_state=st["seed"]) if k != "linear" else {})
        for k, p in st["model_params"].items()
    }
    out = []
    for n, (tr, te) in enumerate(splits):
        ctx.check_cancelled()
        res = protocol.run_split(Z, E, tr, te, st["methods"], params)
        out.append({k: res[k]["mse"] for k in st["methods"]})
        ctx.progress((n + 1) / max(len(splits), 1), f"split {s0 + n + 1}")
    return {"range": [s0, s1], "mse": out, "n": int(len(E)), "n_features": int(Z.shape[1]),
            "settings": st}


def _assemble(st: dict, n: int, n_features: int, per_split: list[dict], elapsed: float) -> dict:
    """A report in :func:`app.style.evaluation.evaluate_protocol`'s layout from split MSEs."""
    report: dict[str, Any] = {
        "settings": {
            "n_examples": n,
            "n_features": n_features,
            "n_splits": st["splits"],
            "test_size": st["test_size"],
            "n_test": st["test_size"],
            "seed": st["seed"],
            "cv": st["cv"],
            "methods": st["methods"],
            "model_params": st["model_params"],
            "n_jobs": "child jobs",
        },
        "methods": {},
        "per_split": {},
        "elapsed_s": elapsed,
    }
    for kind in st["methods"]:
        M = np.array([s[kind] for s in per_split])
        entry: dict[str, Any] = {
            f: {"mse_mean": float(M[:, i].mean()), "mse_std": float(M[:, i].std())}
            for i, f in enumerate(FACTORS)
        }
        entry["mean"] = {"mse_mean": float(M.mean()), "mse_std": float(M.mean(1).std())}
        entry["label"] = MODEL_LABELS[kind]
        report["methods"][kind] = entry
        report["per_split"][kind] = M.tolist()
    if "linear" in st["methods"] and "linear_share" in st:
        report["headroom"] = protocol.headroom_report(
            report["per_split"], st["linear_share"], st.get("noise_floor"),
            st.get("noise_floor_source", "unknown"),
        )
    return report


def _retest_noise_floor(session: Session, data: TrainingSet) -> tuple[list | None, str]:
    """The test-MSE floor of the rows from hidden repeats (see the module notes)."""
    experts = session.scalars(
        select(Label).where(Label.source == "expert", Label.annotator_id.is_not(None))
        .order_by(Label.id)
    ).all()
    first = {(lb.annotator_id, lb.item_key): lb for lb in experts if not lb.is_repeat}
    pairs = [(first[(lb.annotator_id, lb.item_key)], lb) for lb in experts
             if lb.is_repeat and (lb.annotator_id, lb.item_key) in first]
    cal = combined_efforts(session).calibration

    def corrected(labels: list[Label]) -> np.ndarray:
        E = np.array([[lb.flow, lb.weight, lb.time] for lb in labels]).reshape(-1, 3)
        who = [str(lb.annotator_id) for lb in labels]
        return cal.correct(who, E) if cal is not None and len(labels) else E

    a = corrected([p for p, _ in pairs])
    b = corrected([q for _, q in pairs])
    floor = noise_floor(a, b, data.row_label_counts)
    return (None if floor is None else floor.tolist()), f"{len(pairs)} hidden test-retest repeats"


def _chart_png(report: dict, evaluation_id: int) -> bytes:
    return table1_png(report, title=f"Evaluation {evaluation_id}: test MSE")


def _store(ctx: TaskContext, row: Evaluation, report: dict) -> dict:
    report.pop("per_split", None)
    chart = _chart_png(report, row.id)  # before the first write
    row.report = _finite(report)
    row.markdown = protocol.report_to_markdown(report)
    row.chart_png = chart
    row.status = "succeeded"
    ctx.session.flush()
    return {
        "evaluation_id": row.id,
        "mean_mse": {k: v["mean"]["mse_mean"] for k, v in report["methods"].items()},
    }


def _finite(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value


def run_evaluation(ctx: TaskContext, payload: EvaluationPayload) -> dict:
    """Task ``evaluations.run``: the whole protocol, split into child jobs when large."""
    row = _get_row(ctx, payload.evaluation_id)
    if ctx.resumed:
        parts = ctx.children_results()
        per_split = [s for p in parts for s in p["mse"]]
        first = parts[0]
        report = _assemble(first["settings"], first["n"], first["n_features"], per_split, 0.0)
        return _store(ctx, row, report)
    data = training_set(ctx.session)
    Z, E = data.Z, data.E
    st = _settings(payload, len(E))
    st["noise_floor"], st["noise_floor_source"] = _retest_noise_floor(ctx.session, data)
    st["linear_share"] = _finite(protocol.linear_share_of(Z, E).tolist())
    row.status = "running"
    if st["splits"] > CHUNK_SPLITS:
        chunks = [
            EvaluationSplitsPayload.build(
                evaluation_id=row.id, range=(s, min(s + CHUNK_SPLITS, st["splits"])),
                settings=st, Z=Z.tolist(), E=E.tolist(),
            )
            for s in range(0, st["splits"], CHUNK_SPLITS)
        ]
        ctx.spawn_children(SPLITS_TASK, chunks)
        return WAIT_FOR_CHILDREN
    t0 = time.perf_counter()
    ctx.progress(0.05, f"{st['splits']} splits of {len(E)} blends")
    report = protocol.evaluate_protocol(
        Z,
        E,
        methods=st["methods"],
        n_splits=st["splits"],
        test_size=st["test_size"],
        seed=st["seed"],
        model_params=st["model_params"],
        cv=st["cv"],
        noise_floor=st["noise_floor"],
        noise_floor_source=st["noise_floor_source"],
    )
    logger.info("evaluation %s: %d splits in %.1f s", row.id, st["splits"],
                time.perf_counter() - t0)
    return _store(ctx, row, report)


def _read(session: Session, row: Evaluation) -> dict[str, Any]:
    return {
        "id": row.id,
        "status": status_from_job(session, row.status, row.job_id),
        "settings": row.settings or {},
        "report": row.report,
        "markdown": row.markdown,
        "job_id": row.job_id,
        "created_at": row.created_at,
    }


def get_evaluation(session: Session, evaluation_id: int) -> dict[str, Any]:
    """The evaluation as ``EvaluationRead`` data; its status follows a failed job."""
    row = session.get(Evaluation, evaluation_id)
    if row is None:
        raise NotFound(f"evaluation {evaluation_id} not found")
    return _read(session, row)


def list_evaluations(
    session: Session, *, status: str | None = None, limit: int = 50, offset: int = 0
) -> dict[str, Any]:
    """``{"items", "total"}`` newest first, optionally by stored status."""
    conditions = [] if status is None else [Evaluation.status == status]
    total = session.scalar(select(func.count()).select_from(Evaluation).where(*conditions))
    items = session.scalars(
        select(Evaluation).where(*conditions).order_by(Evaluation.id.desc())
        .limit(limit).offset(offset)
    ).all()
    return {"items": [_read(session, r) for r in items], "total": int(total or 0)}


def evaluation_chart(session: Session, evaluation_id: int) -> bytes:
    """The stored Table 1 chart; :class:`Conflict` until the evaluation has finished."""
    row = session.get(Evaluation, evaluation_id)
    if row is None:
        raise NotFound(f"evaluation {evaluation_id} not found")
    if row.chart_png is None:
        raise Conflict(f"evaluation {evaluation_id} has no chart yet (status {row.status})")
    return row.chart_png
