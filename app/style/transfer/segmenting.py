"""Step 1 of the transfer (sec. 7.1, eq. 8-11): the input segmented against the database.

`segment_input` checks the input against the database (skeleton, frame rate), takes its
content features in the database's joint charts and feature metric, and segments them
against the database fragments (`app.motion.segmentation.segment`), or against the
fragments a template prefilter or the medoids let through. The result (`Segmented`)
depends only on the input, the database and the segmentation options, so one call serves
any number of targets: `app.style.transfer.synthesis.synthesize` takes it from there, and
`app.style.transfer.pipeline.transfer_style` runs both.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Callable

import numpy as np

from app.motion import pose as pose_mod
from app.motion.charts import to_chart
from app.motion.errors import MotionError, ShapeError, SkeletonMismatch
from app.motion.segmentation import DEFAULT_MIN_RATIO, segment
from app.motion.skeleton import Motion
from app.motion.template_filter import segment_prefiltered
from app.style.transfer.database import TransferDatabase
from app.style.transfer.targets import snippet_targets

log = logging.getLogger(__name__)

__all__ = [
    "DEFAULT_MAX_RATIO",
    "PREFILTER_MIN_FRAGMENTS",
    "Progress",
    "Segmented",
    "check_goal",
    "input_features",
    "report_progress",
    "segment_input",
]

#: Longest input snippet relative to its matched fragment. A style changes a clip's
#: duration far more than a time warp of the same take: Bandai's bye lasts 110 frames in
#: the normal and angry takes and 328 in the feminine one. Measured on whole bow, bye and
#: guide clips of each of the 12 styles held out of the database (two orders, 24 inputs):
#: 3.0 gets 13 content sequences and 5 sets of boundaries (within 2 frames) right, the
#: segmentation default of 2.0 12 and 4; 4.0 or no bound gives the same as 3.0.
DEFAULT_MAX_RATIO = 3.0
#: Databases with at least this many fragments are segmented against the template
#: prefilter's candidates, refined through the content neighbours and the snippets'
#: fragments of least SSD (`app.motion.template_filter.segment_prefiltered`): on 2,000
#: generated Bandai fragments a 60 s input took 3.2 s instead of 15.9 s with the same
#: result (neighbours only); on 20,000, 7.0-8.6 s instead of 69-92 s, the same result in 3
#: of 3 cases (``bench.bench_segment_large``).
PREFILTER_MIN_FRAGMENTS = 1000

#: ``progress(fraction, message)``, called as a transfer advances (fraction in [0, 1]).
Progress = Callable[[float, str], None]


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


def check_goal(Y: Motion, target, keyframes) -> None:
    """Refuse anything but exactly one of ``target`` and ``keyframes``, and a bad target."""
    if (target is None) == (keyframes is None):
        raise ShapeError("give exactly one of target and keyframes")
    if target is not None:
        snippet_targets(target, [(0, Y.n_frames)], Y.n_frames)


def report_progress(progress: Progress | None, fraction: float, message: str) -> None:
    """Call ``progress`` (if any) with ``fraction`` clipped to [0, 1]."""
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

    Parameters
    ----------
    Y : Motion
        Input on the database's skeleton and frame rate.
    database : TransferDatabase
        From `build_database`.
    target, keyframes : optional
        When given (as to `transfer_style`), validated before the (slow) segmentation.
    min_ratio, max_ratio, transition_penalty
        Segmentation options (`app.motion.segmentation.segment`); ``max_ratio`` defaults
        to `DEFAULT_MAX_RATIO` (3.0), wider than the segmentation's own 2.0, because a
        style stretches a clip far more than a time warp does. When the length bounds
        leave no segmentation, the input is segmented without them (with a warning).
    use_medoids : bool
        Segment against ``database.medoids`` only (faster on large databases; the
        neighbour search then starts from the representative). Takes precedence over
        ``prefilter``.
    prefilter : bool, optional
        Segment against the fragments whose summary is near some window of the input,
        then against the used ones and their content neighbours
        (`app.motion.template_filter.segment_prefiltered`); default from
        `PREFILTER_MIN_FRAGMENTS` fragments.
    progress : callable(fraction, message), optional

    Raises
    ------
    SkeletonMismatch
        If ``Y`` is on a different skeleton or frame rate than the database.
    ShapeError
        If the options are invalid.
    """
    _check_input(Y, database)
    if target is not None or keyframes is not None:
        check_goal(Y, target, keyframes)
    if use_medoids and not database.medoids:
        raise ShapeError("use_medoids=True but the database has no medoids")
    feats_in = input_features(Y, database)
    report_progress(progress, 0.02, "segmenting")
    t0 = time.perf_counter()
    warnings: list[str] = []
    if prefilter is None:
        prefilter = database.n_fragments >= PREFILTER_MIN_FRAGMENTS
    how = dict(use_medoids=use_medoids, prefilter=prefilter, transition_penalty=transition_penalty)
    try:
        seg = _segment(feats_in, database, min_ratio=min_ratio, max_ratio=max_ratio, **how)
    except MotionError as exc:
        if min_ratio is None and max_ratio is None:
            raise
        msg = f"{exc}; segmented without length bounds instead"
        warnings.append(msg)
        log.warning(msg)
        seg = _segment(feats_in, database, min_ratio=None, max_ratio=None, **how)
    seconds = time.perf_counter() - t0
    report_progress(progress, 0.2, f"segmented into {len(seg.snippets)} snippets")
    return Segmented(Y, database, feats_in, seg, tuple(warnings), seconds)


def _check_input(Y: Motion, database: TransferDatabase) -> None:
    """Refuse an input on another skeleton or frame rate than the database's."""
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


def input_features(Y: Motion, database: TransferDatabase) -> np.ndarray:
    """Content features of ``Y`` as the database's fragments have them, (F_in, D).

    The pose array in the database's joint charts, its content features, and the learned
    content metric when the database has one.
    """
    P_in = to_chart(pose_mod.encode(Y), database.charts)
    feats_in = pose_mod.content_features(P_in)
    if database.metric is not None:
        feats_in = np.ascontiguousarray(feats_in @ database.metric)
    return feats_in


def _segment(feats_in, database: TransferDatabase, *, use_medoids: bool, prefilter: bool,
             **options):
    """The segmentation against the medoids, the prefilter's fragments (refined through the
    content neighbours and the snippets' fragments of least SSD,
    `app.motion.template_filter.segment_prefiltered`), or all."""
    if use_medoids:
        return segment(feats_in, database.features, candidates=database.medoids, **options)
    if prefilter:
        seg = segment_prefiltered(feats_in, database.features, database.template_index,
                                  database.segment_neighbours, search=database.segment_search,
                                  **options)
        log.info("segmented against %d of %d fragments (template prefilter)",
                 len(seg.candidates), database.n_fragments)
        return seg
    return segment(feats_in, database.features, **options)
