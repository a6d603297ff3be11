"""Blend generation (sec. 5): space-time interpolations of content-matched fragment pairs.

This module is the database side of blend planning: it loads the candidate pairs (content
matches: same cluster, hence same skeleton; fragments with action names only with the same
action, see `app.services.matching`) and their fragments' lengths, and hands them to
:func:`app.style.blend_plan.plan_blends`, the planner the dataset folder uses too (pairs
uniform, alpha uniform in ``[alpha_min, alpha_max]`` rounded to 1e-3, seeded; a draw whose
blend would be shorter than ``MIN_BLEND_FRAMES`` or that repeats an earlier one is replaced
by the next draw). The plan depends only on the payload, the stored matches and the
fragments' lengths, so a re-run finds the same samples; a large plan is drawn once by the
parent job and handed out in slices to child jobs. A blend already stored for (pair, alpha,
seed) is reused, never duplicated.

Each blend gets the quality metrics of the motion core and a flag when it is clearly worse
than its two seeds (foot skating, jitter, speed outliers), and its machine Effort estimate
(:mod:`app.services.estimates`), computed with the blend before the first write.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from typing import Any

import numpy as np
from sqlalchemy import func, or_, select
from sqlalchemy.orm import Session, aliased

from app.errors import Conflict, InvalidInput, NotFound
from app.motion import interpolation, quality
from app.motion.skeleton import Motion
from app.schemas.tasks import BlendChunkPayload, BlendGenerationPayload, parse_payload
from app.services.estimates import estimate_motions, store_estimate_values
from app.services.job_types import WAIT_FOR_CHILDREN, TaskContext
from app.services.jobs import enqueue_job, scoped_key
from app.services.matching import content_name
from app.services.motion_views import load_item_motion
from app.services.skeletons import motion_to_npz
from app.style.blend_plan import plan_blends
from app.style.vocabulary import ALPHA_RANGE
from app.tables import Blend, ContentMatch, Fragment, Job, Take, TrainedModel

__all__ = [
    "CHUNK_ITEMS",
    "GENERATE_TASK",
    "CHUNK_TASK",
    "candidate_pairs",
    "enqueue_blend_generation",
    "generate_blends",
    "generate_blend_items",
    "generate_blends_chunk",
    "get_blend",
    "json_ready",
    "list_blends",
    "pair_lengths",
    "plan_generation",
]

logger = logging.getLogger(__name__)

GENERATE_TASK = "blends.generate"
CHUNK_TASK = "blends.generate_chunk"
#: Above this many blends, generation is split into child jobs of this many items.
CHUNK_ITEMS = 40
METHOD = "space_time"


def _check_alpha_range(alpha_min: float, alpha_max: float) -> None:
    for name, value in (("alpha_min", alpha_min), ("alpha_max", alpha_max)):
        if not (np.isfinite(value) and ALPHA_RANGE[0] <= value <= ALPHA_RANGE[1]):
            raise InvalidInput(
                f"{name} must be in [{ALPHA_RANGE[0]}, {ALPHA_RANGE[1]}], got {value}"
            )
    if alpha_min > alpha_max:
        raise InvalidInput(f"alpha_min ({alpha_min}) must not exceed alpha_max ({alpha_max})")


def _skeleton_of(session: Session, fragment_id: int) -> int:
    sid = session.scalar(
        select(Take.skeleton_id).join(Fragment, Fragment.take_id == Take.id).where(
            Fragment.id == fragment_id
        )
    )
    if sid is None:
        raise NotFound(f"fragment {fragment_id} not found")
    return int(sid)


def check_blendable(session: Session, fragment_i: int, fragment_j: int) -> None:
    """404 for an unknown fragment, 409 when the two are on different skeletons."""
    si, sj = _skeleton_of(session, fragment_i), _skeleton_of(session, fragment_j)
    if si != sj:
        raise Conflict(
            f"fragments {fragment_i} and {fragment_j} are on different skeletons "
            f"({si} and {sj}); only fragments on the same skeleton can be blended"
        )
    if fragment_i == fragment_j:
        raise InvalidInput("a blend needs two different fragments")


def _same_content(action_i: str, action_j: str) -> bool:
    """False only for two fragments named after different actions."""
    ci, cj = content_name(action_i), content_name(action_j)
    return ci is None or cj is None or ci == cj


def candidate_pairs(session: Session, pair: tuple[int, int] | None = None) -> list[tuple[int, int]]:
    """Content-matched fragment pairs ``(i, j)``, ``i < j``, sorted; or just ``pair``.

    The stored matches are all pairs of a skeleton's fragments, or, above
    ``Settings.matching_graph_above`` fragments, only the edges of its K-nearest-neighbour
    graph (`app.services.matching`): there a candidate pair is two graph neighbours of the
    same content group. Two fragments named after different actions are never a candidate,
    also when a stored match says so (matches written before matching grouped named
    fragments by action); a ``pair`` of two such fragments is a :class:`Conflict`.
    """
    if pair is not None:
        i, j = sorted(int(v) for v in pair)
        check_blendable(session, i, j)
        ai, aj = (session.get(Fragment, f).action for f in (i, j))  # type: ignore[union-attr]
        if not _same_content(ai, aj):
            raise Conflict(
                f"fragments {i} ({ai}) and {j} ({aj}) are different actions; a blend pairs "
                "two fragments of the same action"
            )
        return [(i, j)]
    fi, fj = aliased(Fragment), aliased(Fragment)
    rows = session.execute(
        select(ContentMatch.fragment_i_id, ContentMatch.fragment_j_id, fi.action, fj.action)
        .join(fi, fi.id == ContentMatch.fragment_i_id)
        .join(fj, fj.id == ContentMatch.fragment_j_id)
        .where(ContentMatch.matched.is_(True))
        .order_by(ContentMatch.fragment_i_id, ContentMatch.fragment_j_id)
    ).all()
    return [(int(i), int(j)) for i, j, ai, aj in rows if _same_content(ai, aj)]


def pair_lengths(session: Session, pairs: list[tuple[int, int]]) -> np.ndarray:
    """Frames of the two fragments of each pair, (P, 2) int64."""
    ids = sorted({f for p in pairs for f in p})
    n = dict(session.execute(
        select(Fragment.id, Fragment.end - Fragment.start).where(Fragment.id.in_(ids))
    ).all()) if ids else {}
    return np.array([[n[i], n[j]] for i, j in pairs], dtype=np.int64).reshape(-1, 2)


def enqueue_blend_generation(
    session: Session,
    *,
    count: int,
    alpha_min: float = ALPHA_RANGE[0],
    alpha_max: float = ALPHA_RANGE[1],
    seed: int = 0,
    fragment_i: int | None = None,
    fragment_j: int | None = None,
    estimate: bool = False,
    strategy: str | None = None,
    created_by_id: int | None = None,
    idempotency_key: str | None = None,
) -> Job:
    """Validate and queue a generation run (commits).

    ``strategy``: ``"random"`` samples pairs and alphas uniformly (seeded); ``"active"``
    plans the blends the active model is least sure about (:mod:`app.services.active`).
    None means active when a model is active, else random.

    Raises :class:`InvalidInput` for a bad alpha range or count, :class:`NotFound` for an
    unknown fragment, :class:`Conflict` for fragments on different skeletons or when there
    is no content-matched pair yet (run matching first).
    """
    if count < 1:
        raise InvalidInput(f"count must be >= 1, got {count}")
    _check_alpha_range(alpha_min, alpha_max)
    pair = None
    if (fragment_i is None) != (fragment_j is None):
        raise InvalidInput("give both fragment_i and fragment_j, or neither")
    if fragment_i is not None and fragment_j is not None:
        pair = (fragment_i, fragment_j)
    pairs = candidate_pairs(session, pair)
    if not pairs:
        raise Conflict("no content-matched fragment pairs yet; run content matching first")
    if strategy not in (None, "active", "random"):
        raise InvalidInput(f"strategy must be 'active' or 'random', got {strategy!r}")
    has_model = session.scalar(
        select(TrainedModel.id).where(TrainedModel.active.is_(True)).limit(1)
    ) is not None
    if strategy is None:
        strategy = "active" if has_model else "random"
    if strategy == "active" and not has_model:
        raise Conflict("strategy 'active' needs an active model; train one or use 'random'")
    payload = BlendGenerationPayload(
        strategy=strategy, count=count, alpha_min=alpha_min, alpha_max=alpha_max, seed=seed,
        estimate=estimate, pair=tuple(sorted(pair)) if pair is not None else None,
    )
    job = enqueue_job(
        session,
        GENERATE_TASK,
        payload,
        priority=3,
        idempotency_key=scoped_key(GENERATE_TASK, created_by_id, idempotency_key),
        created_by_id=created_by_id,
    )
    session.commit()
    return job


def _existing_blend(session: Session, i: int, j: int, alpha: float, seed: int) -> Blend | None:
    return session.scalar(
        select(Blend).where(
            Blend.fragment_i_id == i,
            Blend.fragment_j_id == j,
            Blend.alpha == alpha,
            Blend.seed == seed,
        )
    )


def _compute_blend(
    session: Session,
    i: int,
    j: int,
    alpha: float,
    seed: int,
    job_id: int | None,
    cache: dict[int, tuple[Motion, dict]],
) -> tuple[Blend, Motion]:
    """A new (unsaved) blend row and its motion; reads only, so no write lock is held."""
    for fid in (i, j):
        if fid not in cache:
            m = load_item_motion(session, "fragment", fid)
            cache[fid] = (m, quality.quality_report(m))
    (mi, qi), (mj, qj) = cache[i], cache[j]
    motion = interpolation.blend_motions(mi, mj, alpha)
    report = quality.quality_report(motion)
    flagged, reasons = quality.compare_to_seeds(report, [qi, qj])
    blend = Blend(
        fragment_i_id=i,
        fragment_j_id=j,
        alpha=alpha,
        seed=seed,
        method=METHOD,
        n_frames=motion.n_frames,
        motion_npz=motion_to_npz(motion),
        quality=json_ready(dict(report, flag_reasons=reasons)),
        flagged=bool(flagged),
        created_by_job_id=job_id,
    )
    return blend, motion


def json_ready(value: Any) -> Any:
    """Numpy scalars/arrays to plain JSON values; non-finite floats become None."""
    if isinstance(value, dict):
        return {str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_ready(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_ready(value.tolist())
    if isinstance(value, np.bool_ | bool):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating | float):
        v = float(value)
        return v if np.isfinite(v) else None
    return value


def plan_generation(
    session: Session, payload: BlendGenerationPayload | Mapping[str, Any]
) -> list[tuple[int, int, float]]:
    """The generation plan ``[(i, j, alpha), ...]`` of a ``blends.generate`` payload.

    Candidate pairs and their lengths from the database, the plan from
    :func:`app.style.blend_plan.plan_blends` (strategy "active" through
    :func:`app.services.active.plan_active_blends`, which calls it too).
    """
    p = parse_payload(GENERATE_TASK, payload)
    pairs = candidate_pairs(session, p.pair)
    lengths = pair_lengths(session, pairs)
    if p.strategy == "active":
        from app.services.active import plan_active_blends  # it imports the models service

        plan = plan_active_blends(
            session, pairs, p.count, p.alpha_min, p.alpha_max, lengths=lengths
        )[0]
    else:
        plan = plan_blends(pairs, p.count, p.alpha_min, p.alpha_max, seed=p.seed, lengths=lengths)
    if plan.n_short:
        logger.info("blend plan: %d draws replaced, their blends would be too short",
                    plan.n_short)
    return plan.items()


def generate_blend_items(
    ctx: TaskContext, seed: int, plan: list[tuple[int, int, float]]
) -> dict[str, Any]:
    """Compute (or reuse) the blends ``plan`` lists, each ``(i, j, alpha)``.

    Everything is computed before the first write, so on SQLite the write lock is held
    only for the final inserts.
    """
    session = ctx.session
    cache: dict[int, tuple[Motion, dict]] = {}
    rows: list[Blend] = []
    new_rows: list[tuple[Blend, Motion]] = []
    for k, (i, j, alpha) in enumerate(plan):
        ctx.check_cancelled()
        blend = _existing_blend(session, i, j, alpha, seed)
        if blend is None:
            blend, motion = _compute_blend(session, i, j, alpha, seed, ctx.job_id, cache)
            new_rows.append((blend, motion))
        rows.append(blend)
        ctx.progress((k + 1) / max(len(plan), 1), f"blend {k + 1} of {len(plan)}")
    values = estimate_motions(session, [m for _, m in new_rows], partial=True)  # all new
    session.add_all([b for b, _ in new_rows])
    session.flush()
    store_estimate_values(session, [("blend", b.id) for b, _ in new_rows], values)
    return {
        "created": len(new_rows),
        "reused": len(rows) - len(new_rows),
        "flagged": sum(int(b.flagged) for b in rows),
        "blend_ids": [b.id for b in rows],
    }


def _score_new_items(session: Session) -> None:
    """Give the new blends their place in the labelling order: the active model's
    information scores (`app.services.label_queue.refresh_scores`) when a model is active."""
    from app.services.label_queue import refresh_scores  # it imports the models service

    if session.scalar(select(TrainedModel.id).where(TrainedModel.active.is_(True)).limit(1)):
        refresh_scores(session)


def generate_blends(ctx: TaskContext, payload: BlendGenerationPayload) -> dict:
    """Task ``blends.generate``: the whole plan, split into child jobs when large; the new
    blends are scored for the labelling order once they all exist."""
    if ctx.resumed:
        parts = ctx.children_results()
        _score_new_items(ctx.session)
        return {
            "created": sum(p["created"] for p in parts),
            "reused": sum(p["reused"] for p in parts),
            "flagged": sum(p["flagged"] for p in parts),
            "n_blends": sum(len(p["blend_ids"]) for p in parts),
            "chunks": len(parts),
        }
    plan = plan_generation(ctx.session, payload)  # one plan for all children
    if len(plan) > CHUNK_ITEMS:
        fields = payload.model_dump()
        chunks = [
            BlendChunkPayload(
                **fields, items=(k, min(k + CHUNK_ITEMS, len(plan))),
                plan=plan[k : k + CHUNK_ITEMS],
            )
            for k in range(0, len(plan), CHUNK_ITEMS)
        ]
        ctx.progress(0.01, f"queueing {len(chunks)} chunks")
        ctx.spawn_children(CHUNK_TASK, chunks)
        return WAIT_FOR_CHILDREN
    out = generate_blend_items(ctx, payload.seed, plan)
    _score_new_items(ctx.session)
    return {
        "created": out["created"],
        "reused": out["reused"],
        "flagged": out["flagged"],
        "n_blends": len(out["blend_ids"]),
        "chunks": 1,
    }


def generate_blends_chunk(ctx: TaskContext, payload: BlendChunkPayload) -> dict:
    """Child task ``blends.generate_chunk``: the parent's plan items ``payload.plan``."""
    return generate_blend_items(ctx, payload.seed, [tuple(p) for p in payload.plan])


def get_blend(session: Session, blend_id: int) -> Blend:
    blend = session.get(Blend, blend_id)
    if blend is None:
        raise NotFound(f"blend {blend_id} not found")
    return blend


def list_blends(
    session: Session,
    *,
    fragment_id: int | None = None,
    flagged: bool | None = None,
    limit: int = 50,
    offset: int = 0,
) -> tuple[list[Blend], int]:
    """Blends by id, filtered by a source fragment and/or the quality flag."""
    conditions = []
    if fragment_id is not None:
        conditions.append(
            or_(Blend.fragment_i_id == fragment_id, Blend.fragment_j_id == fragment_id)
        )
    if flagged is not None:
        conditions.append(Blend.flagged.is_(flagged))
    total = session.scalar(select(func.count()).select_from(Blend).where(*conditions)) or 0
    items = session.scalars(
        select(Blend).where(*conditions).order_by(Blend.id).limit(limit).offset(offset)
    ).all()
    return list(items), int(total)
