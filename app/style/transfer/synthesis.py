"""Steps 2-6 of the transfer (sec. 7) for one target: `synthesize` on a segmented input.

Per snippet of `app.style.transfer.segmenting.segment_input`'s result: its target, the
content-neighbours of its matched fragment, the eq. 12 search
(`app.style.inversion.invert_style`) and the blended piece (`pieces`); then the joins
(`joins`), the feet (`feet`) and the report (`report`). Each step is a function here;
`synthesize` runs them in order. `app.style.transfer.pipeline.transfer_style` is
`segment_input` followed by `synthesize`.

Options
-------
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
join_share : float
    Most of a join's jump one side takes (`app.style.transfer.joins`).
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
grid_cache : dict, optional
    A dict this call reads and fills with the eq. 12 prediction grid of each
    candidate set (they depend on ``model``, the database and ``n_alpha``, not on the
    target); pass the same dict to later calls with the same ``segmented`` and
    ``model`` to skip the model's predictions (the live preview does).
"""

from __future__ import annotations

import functools
import logging
import time
from typing import NamedTuple

import numpy as np

from app.motion.dtw import ssd
from app.motion.errors import ShapeError
from app.motion.skeleton import Motion
from app.style.inversion import (
    EXTRAPOLATION_PENALTY,
    InversionResult,
    PairGrid,
    invert_style,
    predict_grid,
)
from app.style.reach import DEFAULT_REACH_TOLERANCE, Reach, reach
from app.style.transfer.database import MIN_CANDIDATES, TransferDatabase
from app.style.transfer.feet import clean_up_feet
from app.style.transfer.joins import DEFAULT_MAX_SHARE, join_pieces, join_speed_ratio, joint_speeds
from app.style.transfer.pieces import blend_piece
from app.style.transfer.report import SnippetReport, TransferReport, TransferResult
from app.style.transfer.segmenting import Progress, Segmented, check_goal, report_progress
from app.style.transfer.targets import interpolate_keyframes, snippet_targets

log = logging.getLogger(__name__)

__all__ = [
    "CONTACT_SOURCES",
    "DEFAULT_JOIN_FRAMES",
    "DEFAULT_K_NEIGHBOURS",
    "DEFAULT_MAX_JOIN_FRAMES",
    "TIMINGS",
    "check_options",
    "reach_warning",
    "synthesize",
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
TIMINGS = ("blend", "input")
CONTACT_SOURCES = ("output", "input")


def check_options(
    timing: str, k_neighbours: int | None, join_frames: int, max_join_frames: int
) -> None:
    """Refuse an unknown timing, K below 2 and join widths out of order (ShapeError)."""
    if timing not in TIMINGS:
        raise ShapeError(f"timing must be one of {TIMINGS}, got {timing!r}")
    if k_neighbours is not None and k_neighbours < 2:
        raise ShapeError(f"k_neighbours must be >= 2, got {k_neighbours}")
    if join_frames < 0 or max_join_frames < join_frames:
        raise ShapeError(
            f"need 0 <= join_frames <= max_join_frames, got {join_frames}, {max_join_frames}"
        )


def check_contacts(contacts: str) -> None:
    """Refuse a contact source other than `CONTACT_SOURCES` (ShapeError)."""
    if contacts not in CONTACT_SOURCES:
        raise ShapeError(f"contacts must be one of {CONTACT_SOURCES}, got {contacts!r}")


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


class _Pick(NamedTuple):
    """What the search chose for one snippet (step 2-3), for its report."""

    snippet: object  # app.motion.segmentation.Snippet
    fragment: int
    a: int
    b: int
    inv: InversionResult
    content: float
    far: bool
    requested: np.ndarray
    goal: np.ndarray
    reached: Reach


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

    Per snippet the content-neighbours, the eq. 12 search and the piece; then the joins,
    the feet and the report, whose timings include the segmentation's (in ``segmented``).

    Parameters
    ----------
    segmented : Segmented
        From `segment_input`.
    model : fitted style model
        ``predict(Z) -> (n, 3)`` on z vectors built from ``database.coefficients``.
    target, keyframes
        The goal, exactly one of them, as `app.style.transfer.pipeline.transfer_style`
        documents them.
    k_neighbours, timing, join_frames, max_join_frames, join_share, match_threshold, \
clean_feet, contacts, n_alpha, extrapolation_penalty, clip_to_reach, reach_tolerance, \
progress, grid_cache
        The synthesis options of the module notes.

    Returns
    -------
    TransferResult
        The output motion on the input's skeleton and frame rate, and the report.

    Raises
    ------
    ShapeError
        If the options are invalid.
    """
    t_start = time.perf_counter()
    Y, database, seg = segmented.Y, segmented.database, segmented.seg
    timings: dict[str, float] = {"segmentation": segmented.seconds}
    warnings: list[str] = list(segmented.warnings)
    step = functools.partial(report_progress, progress)
    check_options(timing, k_neighbours, join_frames, max_join_frames)
    check_goal(Y, target, keyframes)
    check_contacts(contacts)
    targets = snippet_goals(Y, seg.snippets, target, keyframes)
    threshold = match_threshold_of(database, k_neighbours, match_threshold)

    # 2-4. per snippet: neighbours, eq. 12, the blended piece
    grids: dict[tuple, PairGrid] = {} if grid_cache is None else grid_cache  # per candidate set
    pieces, picks, spent = _synthesize_pieces(
        segmented, model, targets, grids, threshold, warnings, step, k_neighbours=k_neighbours,
        timing=timing, n_alpha=n_alpha, extrapolation_penalty=extrapolation_penalty,
        clip_to_reach=clip_to_reach,
    )  # fmt: skip

    # 5. concatenation with smooth joins, decoded once
    t0 = time.perf_counter()
    out, starts, joins, widths = join_pieces(
        pieces, Y, database.charts, join_frames, max_join_frames, join_share
    )
    spent[2] += time.perf_counter() - t0
    timings["neighbours"], timings["search"], timings["synthesis"] = (float(x) for x in spent)
    step(0.85, "cleaning up feet")

    # 6. feet
    t0 = time.perf_counter()
    out, skate_before, skate_after = clean_up_feet(
        out, Y, seg.snippets, starts, contacts, clean_feet
    )
    timings["clean_up"] = time.perf_counter() - t0

    ratio = join_speed_ratio(joint_speeds(out), joins, widths)
    summary = _summary(picks, starts, database, reach_tolerance, clip_to_reach, warnings)
    timings["total"] = segmented.seconds + time.perf_counter() - t_start
    report = TransferReport(
        **summary,
        output_frames=out.n_frames,
        input_frames=Y.n_frames,
        timing=timing,
        join_speed_ratio=ratio,
        foot_skating_before=skate_before,
        foot_skating_after=skate_after,
        match_threshold=threshold,
        reach_tolerance=float(reach_tolerance),
        clip_to_reach=bool(clip_to_reach),
        warnings=warnings,
        timings_s=timings,
    )
    step(1.0, "done")
    return TransferResult(out, report)


def _synthesize_pieces(
    segmented: Segmented,
    model,
    targets: np.ndarray,
    grids: dict,
    threshold: float,
    warnings: list[str],
    step,
    **options,
) -> tuple[list[np.ndarray], list[_Pick], np.ndarray]:
    """Steps 2-4 for every snippet in order: the pieces, the picks, the seconds spent.

    A snippet whose content SSD exceeds ``threshold`` is flagged: its warning is added to
    ``warnings`` and logged. ``step(fraction, message)`` reports progress after each.
    The seconds are those on the neighbours, the search and the synthesis, summed.
    """
    database, snippets = segmented.database, segmented.seg.snippets
    pieces: list[np.ndarray] = []
    picks: list[_Pick] = []
    spent = np.zeros(3)
    n_snip = len(snippets)
    for n, s in enumerate(snippets):
        piece, pick, seconds = _snippet_piece(
            segmented, model, s, targets[n], grids, threshold, **options
        )
        pieces.append(piece)
        picks.append(pick)
        spent += seconds
        if pick.far:
            msg = (
                f"input frames {s.input_start}-{s.input_end}: content SSD {pick.content:.4g} "
                f"to the closest fragment {database.ids[pick.fragment]!r} exceeds the "
                f"matching threshold {threshold:.4g}; the database has no close match for "
                "this part"
            )
            warnings.append(msg)
            log.warning(msg)
        step(0.2 + 0.6 * (n + 1) / n_snip, f"synthesized snippet {n + 1}/{n_snip}")
    return pieces, picks, spent


def _summary(
    picks: list[_Pick],
    starts,
    database: TransferDatabase,
    reach_tolerance: float,
    clip_to_reach: bool,
    warnings: list[str],
) -> dict:
    """The report's snippets, frame-weighted predicted Effort and out-of-reach snippets.

    Snippets whose target lies farther than ``reach_tolerance`` from what their
    candidates' blends reach get one warning, added to ``warnings`` and logged.
    """
    snippet_reports = _snippet_reports(picks, starts, database, reach_tolerance)
    out_of_reach = [n for n, r in enumerate(snippet_reports) if r.unreachable]
    if out_of_reach:
        msg = reach_warning(snippet_reports, out_of_reach, reach_tolerance, clip_to_reach)
        warnings.append(msg)
        log.warning(msg)
    weights = [r.output_end - r.output_start for r in snippet_reports]
    preds = [p.inv.predicted for p in picks]
    overall = np.average(np.asarray(preds), axis=0, weights=np.asarray(weights, float))
    return {
        "snippets": snippet_reports,
        "predicted": tuple(float(x) for x in overall),
        "unreachable_snippets": out_of_reach,
    }


def snippet_goals(Y: Motion, snippets, target, keyframes) -> np.ndarray:
    """Each snippet's target Effort, (N, 3): from the keyframes at its middle, or the target
    (one, or the mean of its frames' on a trajectory)."""
    if keyframes is not None:
        mids = np.array([(s.input_start + s.input_end) / 2.0 * Y.frame_time for s in snippets])
        return interpolate_keyframes(keyframes, mids)
    return snippet_targets(target, [(s.input_start, s.input_end) for s in snippets], Y.n_frames)


def match_threshold_of(
    database: TransferDatabase, k_neighbours: int | None, match_threshold: float | None
) -> float:
    """The content SSD above which a snippet is far from the database: the given one, or
    `TransferDatabase.default_threshold` for K (`MIN_CANDIDATES` with the default K)."""
    if match_threshold is None:
        return database.default_threshold(
            MIN_CANDIDATES if k_neighbours is None else k_neighbours
        )
    return float(match_threshold)


def _snippet_piece(
    segmented: Segmented,
    model,
    s,
    requested: np.ndarray,
    grids: dict,
    threshold: float,
    *,
    k_neighbours: int | None,
    timing: str,
    n_alpha: int,
    extrapolation_penalty: float,
    clip_to_reach: bool,
) -> tuple[np.ndarray, _Pick, np.ndarray]:
    """Steps 2-4 for one snippet: its neighbours, the eq. 12 pick and the blended piece.

    Returns the piece (pose rows in the database's charts), what was picked, and the
    seconds spent on the neighbours, the search and the synthesis. ``grids`` holds the
    eq. 12 prediction grid of each candidate set and is filled as needed.
    """
    database = segmented.database
    t0 = time.perf_counter()
    i = s.fragment
    content = float(ssd(segmented.feats_in[s.input_start : s.input_end], database.features[i]))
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
    reached = reach(grid, requested)
    goal = reached.clip(requested) if clip_to_reach else requested
    inv = invert_style(
        model, goal, C_n, E_n, grid=grid, extrapolation_penalty=extrapolation_penalty
    )
    t2 = time.perf_counter()
    a, b = int(neigh[inv.k]), int(neigh[inv.l])
    piece = blend_piece(database, a, b, inv.alpha, s.n_frames if timing == "input" else None)
    t3 = time.perf_counter()
    pick = _Pick(s, i, a, b, inv, content, content > threshold, requested, goal, reached)
    return piece, pick, np.array([t1 - t0, t2 - t1, t3 - t2])


def _snippet_reports(
    picks: list[_Pick], starts, database: TransferDatabase, reach_tolerance: float
) -> list[SnippetReport]:
    """One `SnippetReport` per pick, placed at its output frames, reach flagged."""
    reports = []
    for p, o0, o1 in zip(picks, starts[:-1], starts[1:], strict=True):
        s, inv, reached, tg = p.snippet, p.inv, p.reached, p.requested
        target_distance = min(reached.distance, float(np.linalg.norm(inv.predicted - tg)))
        report = SnippetReport(
            input_start=s.input_start,
            input_end=s.input_end,
            fragment=database.ids[p.fragment],
            pair=(database.ids[p.a], database.ids[p.b]),
            alpha=float(inv.alpha),
            predicted=tuple(float(x) for x in inv.predicted),
            target=tuple(float(x) for x in p.goal),
            distance=float(inv.distance),
            requested_target=tuple(float(x) for x in tg),
            reachable_min=tuple(float(x) for x in reached.minimum),
            reachable_max=tuple(float(x) for x in reached.maximum),
            target_distance=target_distance,
            unreachable=target_distance > reach_tolerance,
            content_ssd=p.content,
            far=bool(p.far),
            output_start=int(o0),
            output_end=int(o1),
        )
        reports.append(report)
    return reports
