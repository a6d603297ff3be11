"""The transfer pipeline (sec. 7): `transfer_style` restyles one input with a database.

Steps (see the package notes of `app.style.transfer`): segmentation against the database
fragments (eq. 8-11), per snippet the content-neighbours and the eq. 12 search
(`app.style.inversion.invert_style`), synthesis of each piece (`pieces`), joins
(`joins`), feet (`feet`), and the report (`report`). `restyle` is what the service's job
and the offline ``motionstyle transfer`` both call: it builds the database from the
fragments their adapters loaded (`database.database_from_table`) and runs `transfer_style`.
`transfer_style` is `segment_input` (step 1, depends on the input and the database only)
followed by `synthesize` (the rest, for one target); the live preview keeps the first and
calls the second per target.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import time
from collections.abc import Callable

import numpy as np

from app.motion import pose as pose_mod
from app.motion.charts import from_chart, to_chart
from app.motion.dtw import ssd
from app.motion.errors import MotionError, ShapeError, SkeletonMismatch
from app.motion.segmentation import DEFAULT_MIN_RATIO, segment
from app.motion.skeleton import Motion
from app.motion.template_filter import window_candidates
from app.style.inversion import EXTRAPOLATION_PENALTY, PairGrid, invert_style, predict_grid
from app.style.reach import DEFAULT_REACH_TOLERANCE, reach
from app.style.transfer.database import (
    MIN_CANDIDATES,
    FragmentTable,
    TransferDatabase,
    database_from_table,
)
from app.style.transfer.feet import detect_contacts, foot_cleanup, map_contacts, skating_speed
from app.style.transfer.joins import (
    DEFAULT_MAX_SHARE,
    join_speed_ratio,
    joint_speeds,
    smooth_joins,
)
from app.style.transfer.pieces import blend_piece
from app.style.transfer.report import SnippetReport, TransferReport, TransferResult
from app.style.transfer.targets import interpolate_keyframes, snippet_targets

log = logging.getLogger(__name__)

__all__ = [
    "CONTACT_SOURCES",
    "DEFAULT_JOIN_FRAMES",
    "DEFAULT_K_NEIGHBOURS",
    "DEFAULT_MAX_JOIN_FRAMES",
    "DEFAULT_MAX_RATIO",
    "PREFILTER_MIN_FRAGMENTS",
    "TIMINGS",
    "Segmented",
    "reach_warning",
    "restyle",
    "segment_input",
    "synthesize",
    "transfer_style",
]

#: K of eq. 12 when not given: None, each snippet's candidates are every fragment of its
#: matched fragment's content (`TransferDatabase.candidate_count`: 5 to 16; 5 without
#: content labels).
DEFAULT_K_NEIGHBOURS: int | None = None
#: Join spread, least and most frames per side. Wider spreads add less motion to the
#: pieces; measured with per-snippet targets on the 60 s bench input, the largest distance
#: of an output slice's rating from its standalone blend's (foot clean-up off) was 0.19 at
#: 6 / 30, 0.08 at 30 / 60; 20 / 40 keeps the joins' own skating near 6 / 30's.
DEFAULT_JOIN_FRAMES = 20
DEFAULT_MAX_JOIN_FRAMES = 40
#: Longest input snippet relative to its matched fragment. A style changes a clip's
#: duration far more than a time warp of the same take: Bandai's bye lasts 110 frames in
#: the normal and angry takes and 328 in the feminine one. Measured on whole bow, bye and
#: guide clips of each of the 12 styles held out of the database (two orders, 24 inputs):
#: 3.0 gets 13 content sequences and 5 sets of boundaries (within 2 frames) right, the
#: segmentation default of 2.0 12 and 4; 4.0 or no bound gives the same as 3.0.
DEFAULT_MAX_RATIO = 3.0
#: Databases with at least this many fragments are segmented against the template
#: prefilter's candidates (`app.motion.template_filter`): on 2,000 generated Bandai
#: fragments a 60 s input took 2.0-2.2 s instead of 12-21 s, with the same result in 1 of
#: 2 cases and a 0.45 % higher cost in the other (``bench.bench_segment_large``).
PREFILTER_MIN_FRAGMENTS = 1000
TIMINGS = ("blend", "input")
CONTACT_SOURCES = ("output", "input")

Progress = Callable[[float, str], None]


def reach_warning(
    snippets: list[SnippetReport], out_of_reach: list[int], tolerance: float, clipped: bool
) -> str:
    """One warning naming every snippet whose target the database's blends cannot reach."""
    parts = [
        f"#{n + 1} (input frames {snippets[n].input_start}-{snippets[n].input_end}, "
        f"{snippets[n].target_distance:.2f} away)"
        for n in out_of_reach
    ]
    return (
        f"the target is out of reach of the database's blends in {len(out_of_reach)} of "
        f"{len(snippets)} snippets (predicted Effort of every blend of their candidates "
        f"more than {tolerance:g} from it): {', '.join(parts)}; those snippets get the "
        "nearest reachable style"
        + (" of the target clamped to their reachable range" if clipped else "")
    )


def restyle(
    Y: Motion, fragments: FragmentTable, model, target=None, **options
) -> TransferResult:
    """Restyle ``Y`` with the labelled fragments of ``fragments`` (one call per transfer).

    The database is `database_from_table` of ``fragments``; ``target`` and ``options``
    (``keyframes``, ``progress``, ...) go to `transfer_style` unchanged.
    """
    return transfer_style(Y, database_from_table(fragments), model, target, **options)


def transfer_style(
    Y: Motion,
    database: TransferDatabase,
    model,
    target=None,
    *,
    keyframes=None,
    k_neighbours: int | None = DEFAULT_K_NEIGHBOURS,
    timing: str = "blend",
    join_frames: int = DEFAULT_JOIN_FRAMES,
    max_join_frames: int = DEFAULT_MAX_JOIN_FRAMES,
    join_share: float = DEFAULT_MAX_SHARE,
    min_ratio: float | None = DEFAULT_MIN_RATIO,
    max_ratio: float | None = DEFAULT_MAX_RATIO,
    transition_penalty: float = 0.0,
    use_medoids: bool = False,
    prefilter: bool | None = None,
    match_threshold: float | None = None,
    clean_feet: bool = True,
    contacts: str = "output",
    n_alpha: int = 31,
    extrapolation_penalty: float = EXTRAPOLATION_PENALTY,
    clip_to_reach: bool = False,
    reach_tolerance: float = DEFAULT_REACH_TOLERANCE,
    progress: Progress | None = None,
) -> TransferResult:
    """Restyle ``Y`` to a target Effort by piecewise synthesis (sec. 7).

    Parameters
    ----------
    Y : Motion
        Input on the database's skeleton and frame rate.
    database : TransferDatabase
        From `build_database`.
    model : fitted style model
        ``predict(Z) -> (n, 3)`` on z vectors built from ``database.coefficients``.
    target : (3,) or (F_in, 3) array_like, optional
        One target Effort (flow, weight, time) for the whole input, or a trajectory with
        one per input frame; each snippet then aims at the mean of its frames' targets.
    keyframes : sequence of (time_s, (flow, weight, time)), optional
        Targets over the input's time line (seconds from its first frame), linearly
        interpolated; each snippet uses the value at its middle. Exactly one of
        ``target`` and ``keyframes`` must be given.
    k_neighbours : int, optional
        K, the content-neighbours searched per snippet (>= 2). Default: every fragment of
        the matched fragment's content, 5 to 16 of them
        (`TransferDatabase.candidate_count`), so the database's own take of a style is
        among the candidates; 5 by content SSD without content labels.
    timing : {"blend", "input"}
        Keep each blend's own timing (paper) or resample it to the snippet's duration.
    join_frames : int
        Least frames on each side of a join over which its jump is spread (>= 0; 0
        turns the smoothing off).
    max_join_frames : int
        Most frames per side; a large jump (compared to how fast the neighbouring pieces
        move) is spread over more frames, up to this and half of each piece.
    min_ratio, max_ratio, transition_penalty
        Segmentation options (`app.motion.segmentation.segment`); ``max_ratio`` defaults
        to `DEFAULT_MAX_RATIO` (3.0), wider than the segmentation's own 2.0, because a
        style stretches a clip far more than a time warp does.
    use_medoids : bool
        Segment against ``database.medoids`` only (faster on large databases; the
        neighbour search then starts from the representative).
    prefilter : bool, optional
        Segment against the fragments whose summary is near some window of the input
        (`app.motion.template_filter`); default from `PREFILTER_MIN_FRAGMENTS` fragments.
    match_threshold : float, optional
        Normalised content SSD above which a snippet is flagged as far from the database;
        default `TransferDatabase.default_threshold`.
    clean_feet : bool
        Run the foot-skate clean-up.
    contacts : {"output", "input"}
        Where foot contacts come from. ``"output"`` (default) detects them on the
        synthesized motion (feet low and slow there), so a foot is never frozen while the
        blend moves it; ``"input"`` detects them on ``Y`` and carries them over snippet by
        snippet (`map_contacts`), keeping the input's planting where the blend's timing
        follows it closely. Skating before and after is measured on the same contacts.
    n_alpha : int
        Alpha samples per pair in eq. 12 (and of the reach, `app.style.reach`).
    extrapolation_penalty : float
        Guard of eq. 12 against the model's extrapolation beyond alpha in [0, 1]
        (`app.style.inversion.EXTRAPOLATION_PENALTY`; 0 is the paper's plain eq. 12).
    clip_to_reach : bool
        Clamp each snippet's target factor by factor into the range its candidates'
        blends reach before eq. 12, so the factors that can be met are met and only the
        out-of-range ones give way (moving the target to its nearest reachable point
        would change nothing: eq. 12 already picks that point).
    reach_tolerance : float
        Distance of a target from the reachable set above which its snippet is flagged
        as out of reach (reported and logged as a warning).
    progress : callable(fraction, message), optional
        Called as work advances (fraction in [0, 1]).

    Returns
    -------
    TransferResult
        The output motion on ``Y``'s skeleton and frame rate, and the report.

    Raises
    ------
    SkeletonMismatch
        If ``Y`` is on a different skeleton or frame rate than the database.
    ShapeError
        If the options are invalid.
    """
    if timing not in TIMINGS:
        raise ShapeError(f"timing must be one of {TIMINGS}, got {timing!r}")
    if k_neighbours is not None and k_neighbours < 2:
        raise ShapeError(f"k_neighbours must be >= 2, got {k_neighbours}")
    if join_frames < 0 or max_join_frames < join_frames:
        raise ShapeError(
            f"need 0 <= join_frames <= max_join_frames, got {join_frames}, {max_join_frames}"
        )
    if (target is None) == (keyframes is None):
        raise ShapeError("give exactly one of target and keyframes")
    if contacts not in CONTACT_SOURCES:
        raise ShapeError(f"contacts must be one of {CONTACT_SOURCES}, got {contacts!r}")
    segmented = segment_input(
        Y,
        database,
        target=target,
        keyframes=keyframes,
        min_ratio=min_ratio,
        max_ratio=max_ratio,
        transition_penalty=transition_penalty,
        use_medoids=use_medoids,
        prefilter=prefilter,
        progress=progress,
    )
    return synthesize(
        segmented,
        model,
        target,
        keyframes=keyframes,
        k_neighbours=k_neighbours,
        timing=timing,
        join_frames=join_frames,
        max_join_frames=max_join_frames,
        join_share=join_share,
        match_threshold=match_threshold,
        clean_feet=clean_feet,
        contacts=contacts,
        n_alpha=n_alpha,
        extrapolation_penalty=extrapolation_penalty,
        clip_to_reach=clip_to_reach,
        reach_tolerance=reach_tolerance,
        progress=progress,
    )


@dataclasses.dataclass(frozen=True)
class Segmented:
    """The input segmented against a database: what `synthesize` needs besides the target.

    Depends only on the input, the database and the segmentation options, so one
    `segment_input` serves any number of targets (the live preview keeps it).
    """

    Y: Motion
    database: TransferDatabase
    feats_in: np.ndarray
    seg: object  # app.motion.segmentation result: .snippets
    warnings: tuple[str, ...]
    seconds: float


def _check_goal(Y: Motion, target, keyframes) -> None:
    if (target is None) == (keyframes is None):
        raise ShapeError("give exactly one of target and keyframes")
    if target is not None:
        snippet_targets(target, [(0, Y.n_frames)], Y.n_frames)


def _report(progress: Progress | None, fraction: float, message: str) -> None:
    if progress is not None:
        progress(float(min(1.0, max(0.0, fraction))), message)


def segment_input(
    Y: Motion,
    database: TransferDatabase,
    *,
    target=None,
    keyframes=None,
    min_ratio: float | None = DEFAULT_MIN_RATIO,
    max_ratio: float | None = DEFAULT_MAX_RATIO,
    transition_penalty: float = 0.0,
    use_medoids: bool = False,
    prefilter: bool | None = None,
    progress: Progress | None = None,
) -> Segmented:
    """Step 1 of `transfer_style`: check ``Y`` against ``database`` and segment it (eq. 8-11).

    ``target`` / ``keyframes``, when given, are validated before the (slow) segmentation.
    ``prefilter`` segments against the fragments near some window of the input only
    (`app.motion.template_filter`); ``None`` does so from `PREFILTER_MIN_FRAGMENTS`
    fragments on (``use_medoids`` takes precedence). Raises `SkeletonMismatch` and
    `ShapeError` as `transfer_style` does.
    """
    if not isinstance(Y, Motion):
        raise ShapeError(f"Y must be a Motion, got {type(Y).__name__}")
    if not isinstance(database, TransferDatabase):
        raise ShapeError(f"database must be a TransferDatabase, got {type(database).__name__}")
    if Y.skeleton.signature() != database.signature:
        raise SkeletonMismatch(
            "the input is on a different skeleton than the database (joint names, parents "
            f"or channels differ: input joints {list(Y.skeleton.names)[:6]}..., database "
            f"joints {list(database.motions[0].skeleton.names)[:6]}...); retargeting is not "
            "supported"
        )
    ft = database.motions[0].frame_time
    if abs(Y.frame_time - ft) > 1e-6 * ft:
        raise SkeletonMismatch(
            f"the input has frame time {Y.frame_time} s, the database {ft} s; resample first"
        )
    if target is not None or keyframes is not None:
        _check_goal(Y, target, keyframes)
    if use_medoids and not database.medoids:
        raise ShapeError("use_medoids=True but the database has no medoids")
    report_progress = functools.partial(_report, progress)

    # 1. segmentation
    P_in = to_chart(pose_mod.encode(Y), database.charts)
    feats_in = pose_mod.content_features(P_in)
    if database.metric is not None:
        feats_in = np.ascontiguousarray(feats_in @ database.metric)
    report_progress(0.02, "segmenting")
    t0 = time.perf_counter()
    warnings: list[str] = []
    if prefilter is None:
        prefilter = database.n_fragments >= PREFILTER_MIN_FRAGMENTS
    candidates = None
    if use_medoids:
        candidates = database.medoids
    elif prefilter:
        candidates = window_candidates(feats_in, database.template_index)
        log.info(
            "segmenting against %d of %d fragments (template prefilter)",
            len(candidates), database.n_fragments,
        )
    seg_options = dict(transition_penalty=transition_penalty, candidates=candidates)
    try:
        seg = segment(
            feats_in,
            database.features,
            min_ratio=min_ratio,
            max_ratio=max_ratio,
            **seg_options,
        )
    except MotionError as exc:
        if min_ratio is None and max_ratio is None:
            raise
        msg = f"{exc}; segmented without length bounds instead"
        warnings.append(msg)
        log.warning(msg)
        seg = segment(feats_in, database.features, min_ratio=None, max_ratio=None, **seg_options)
    seconds = time.perf_counter() - t0
    report_progress(0.2, f"segmented into {len(seg.snippets)} snippets")
    return Segmented(Y, database, feats_in, seg, tuple(warnings), seconds)


def synthesize(
    segmented: Segmented,
    model,
    target=None,
    *,
    keyframes=None,
    k_neighbours: int | None = DEFAULT_K_NEIGHBOURS,
    timing: str = "blend",
    join_frames: int = DEFAULT_JOIN_FRAMES,
    max_join_frames: int = DEFAULT_MAX_JOIN_FRAMES,
    join_share: float = DEFAULT_MAX_SHARE,
    match_threshold: float | None = None,
    clean_feet: bool = True,
    contacts: str = "output",
    n_alpha: int = 31,
    extrapolation_penalty: float = EXTRAPOLATION_PENALTY,
    clip_to_reach: bool = False,
    reach_tolerance: float = DEFAULT_REACH_TOLERANCE,
    progress: Progress | None = None,
    grid_cache: dict | None = None,
) -> TransferResult:
    """Steps 2-6 of `transfer_style` for one target on a `segment_input` result.

    Per snippet the content-neighbours and the eq. 12 search, the pieces, the joins, the
    feet and the report; the options are `transfer_style`'s. The report's timings include
    the segmentation's (measured once, in ``segmented``).

    ``grid_cache``: a dict this call reads and fills with the eq. 12 prediction grid of each
    candidate set (they depend on ``model``, the database and ``n_alpha``, not on the
    target); pass the same dict to later calls with the same ``segmented`` and ``model``
    to skip the model's predictions (the live preview does).
    """
    t_start = time.perf_counter()
    Y, database, feats_in, seg = segmented.Y, segmented.database, segmented.feats_in, segmented.seg
    timings: dict[str, float] = {"segmentation": segmented.seconds}
    warnings: list[str] = list(segmented.warnings)
    report_progress = functools.partial(_report, progress)
    if timing not in TIMINGS:
        raise ShapeError(f"timing must be one of {TIMINGS}, got {timing!r}")
    if k_neighbours is not None and k_neighbours < 2:
        raise ShapeError(f"k_neighbours must be >= 2, got {k_neighbours}")
    if join_frames < 0 or max_join_frames < join_frames:
        raise ShapeError(
            f"need 0 <= join_frames <= max_join_frames, got {join_frames}, {max_join_frames}"
        )
    _check_goal(Y, target, keyframes)
    if contacts not in CONTACT_SOURCES:
        raise ShapeError(f"contacts must be one of {CONTACT_SOURCES}, got {contacts!r}")
    J = Y.n_joints


    mids = np.array([(s.input_start + s.input_end) / 2.0 * Y.frame_time for s in seg.snippets])
    if keyframes is not None:
        targets = interpolate_keyframes(keyframes, mids)
    else:
        targets = snippet_targets(
            target, [(s.input_start, s.input_end) for s in seg.snippets], Y.n_frames
        )
    threshold = (
        database.default_threshold(MIN_CANDIDATES if k_neighbours is None else k_neighbours)
        if match_threshold is None
        else float(match_threshold)
    )

    pieces: list[np.ndarray] = []
    reports: list[tuple] = []
    t_neigh = t_search = t_synth = 0.0
    grids: dict[tuple, PairGrid] = {} if grid_cache is None else grid_cache  # per candidate set

    n_snip = len(seg.snippets)
    for n, s in enumerate(seg.snippets):
        t0 = time.perf_counter()
        i = s.fragment
        content = float(ssd(feats_in[s.input_start : s.input_end], database.features[i]))
        # in index order: snippets whose candidate sets are equal (with the default K,
        # every snippet of one content) share one eq. 12 grid
        k = database.candidate_count(i) if k_neighbours is None else k_neighbours
        neigh = np.sort(database.neighbours(i, k))
        t1 = time.perf_counter()
        C_n, E_n = database.coefficients[neigh], database.effort[neigh]
        key = (tuple(neigh.tolist()), n_alpha)
        if key not in grids:
            grids[key] = predict_grid(model, C_n, E_n, n_alpha=n_alpha)
        grid = grids[key]
        reached = reach(grid, targets[n])
        goal = reached.clip(targets[n]) if clip_to_reach else targets[n]
        inv = invert_style(
            model, goal, C_n, E_n, grid=grid, extrapolation_penalty=extrapolation_penalty
        )
        t2 = time.perf_counter()
        a, b = int(neigh[inv.k]), int(neigh[inv.l])
        piece = blend_piece(
            database, a, b, inv.alpha, s.n_frames if timing == "input" else None
        )
        pieces.append(piece)
        t3 = time.perf_counter()
        t_neigh += t1 - t0
        t_search += t2 - t1
        t_synth += t3 - t2
        far = content > threshold
        if far:
            msg = (
                f"input frames {s.input_start}-{s.input_end}: content SSD {content:.4g} to the "
                f"closest fragment {database.ids[i]!r} exceeds the matching threshold "
                f"{threshold:.4g}; the database has no close match for this part"
            )
            warnings.append(msg)
            log.warning(msg)
        reports.append((s, i, a, b, inv, content, far, targets[n], goal, reached))
        report_progress(0.2 + 0.6 * (n + 1) / n_snip, f"synthesized snippet {n + 1}/{n_snip}")

    # 5. concatenation with smooth joins, decoded once
    t0 = time.perf_counter()
    lengths = [len(p) for p in pieces]
    starts = np.concatenate([[0], np.cumsum(lengths)])
    P = np.concatenate(pieces, axis=0)  # joint columns relative to the charts: small
    joins = [int(x) for x in starts[1:-1]]
    P, widths = smooth_joins(
        P, starts, join_frames, max_join_frames, J, max_share=join_share
    )
    # the first frame's root velocity is unused by decode; keep the start where Y starts
    out = pose_mod.decode(from_chart(P, database.charts), Y)
    t_synth += time.perf_counter() - t0
    timings["neighbours"] = t_neigh
    timings["search"] = t_search
    timings["synthesis"] = t_synth
    report_progress(0.85, "cleaning up feet")

    # 6. feet
    t0 = time.perf_counter()
    if contacts == "input":
        feet_in, flags_in = detect_contacts(Y)
        given = (
            feet_in,
            map_contacts(
                flags_in,
                [(s.input_start, s.input_end) for s in seg.snippets],
                list(zip(starts[:-1].tolist(), starts[1:].tolist(), strict=True)),
            ),
        )
    else:
        given = None
    if clean_feet:
        out, skate_before, skate_after = foot_cleanup(out, given)
    elif given is not None:
        skate_before = skate_after = skating_speed(out, *given)
    else:
        skate_before = skate_after = skating_speed(out, *detect_contacts(out))
    timings["clean_up"] = time.perf_counter() - t0

    speeds = joint_speeds(out)
    ratio = join_speed_ratio(speeds, joins, widths)
    snippet_reports = []
    weights = []
    preds = []
    for (s, i, a, b, inv, content, far, tg, goal, reached), o0, o1 in zip(
        reports, starts[:-1], starts[1:], strict=True
    ):
        snippet_reports.append(
            SnippetReport(
                input_start=s.input_start,
                input_end=s.input_end,
                fragment=database.ids[i],
                pair=(database.ids[a], database.ids[b]),
                alpha=float(inv.alpha),
                predicted=tuple(float(x) for x in inv.predicted),
                target=tuple(float(x) for x in goal),
                distance=float(inv.distance),
                requested_target=tuple(float(x) for x in tg),
                reachable_min=tuple(float(x) for x in reached.minimum),
                reachable_max=tuple(float(x) for x in reached.maximum),
                target_distance=min(
                    reached.distance, float(np.linalg.norm(inv.predicted - tg))
                ),
                unreachable=False,
                content_ssd=content,
                far=bool(far),
                output_start=int(o0),
                output_end=int(o1),
            )
        )
        weights.append(int(o1 - o0))
        preds.append(inv.predicted)
    snippet_reports = [
        dataclasses.replace(r, unreachable=r.target_distance > reach_tolerance)
        for r in snippet_reports
    ]
    out_of_reach = [n for n, r in enumerate(snippet_reports) if r.unreachable]
    if out_of_reach:
        msg = reach_warning(snippet_reports, out_of_reach, reach_tolerance, clip_to_reach)
        warnings.append(msg)
        log.warning(msg)
    overall = np.average(np.asarray(preds), axis=0, weights=np.asarray(weights, float))
    timings["total"] = segmented.seconds + time.perf_counter() - t_start
    report = TransferReport(
        snippets=snippet_reports,
        predicted=tuple(float(x) for x in overall),
        output_frames=out.n_frames,
        input_frames=Y.n_frames,
        timing=timing,
        join_speed_ratio=ratio,
        foot_skating_before=skate_before,
        foot_skating_after=skate_after,
        match_threshold=threshold,
        unreachable_snippets=out_of_reach,
        reach_tolerance=float(reach_tolerance),
        clip_to_reach=bool(clip_to_reach),
        warnings=warnings,
        timings_s=timings,
    )
    report_progress(1.0, "done")
    return TransferResult(out, report)
