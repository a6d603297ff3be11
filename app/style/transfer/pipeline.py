"""The transfer pipeline (sec. 7): `transfer_style` restyles one input with a database.

Steps (see the package notes of `app.style.transfer`): segmentation against the database
fragments (eq. 8-11; `segmenting`), then for one target (`synthesis`) per snippet the
content-neighbours and the eq. 12 search (`app.style.inversion.invert_style`), synthesis
of each piece (`pieces`), joins (`joins`), feet (`feet`), and the report (`report`).
`restyle` is what the service's job and the offline ``motionstyle transfer`` both call: it
builds the database from the fragments their adapters loaded
(`database.database_from_table`) and runs `transfer_style`. `transfer_style` is
`segmenting.segment_input` (step 1, depends on the input and the database only) followed
by `synthesis.synthesize` (the rest, for one target); the live preview keeps the first and
calls the second per target.
"""

from __future__ import annotations

from app.motion.errors import ShapeError
from app.motion.segmentation import DEFAULT_MIN_RATIO
from app.motion.skeleton import Motion
from app.style.inversion import EXTRAPOLATION_PENALTY
from app.style.reach import DEFAULT_REACH_TOLERANCE
from app.style.transfer.database import FragmentTable, TransferDatabase, database_from_table
from app.style.transfer.joins import DEFAULT_MAX_SHARE
from app.style.transfer.report import TransferResult
from app.style.transfer.segmenting import DEFAULT_MAX_RATIO, Progress, segment_input
from app.style.transfer.synthesis import (
    DEFAULT_JOIN_FRAMES,
    DEFAULT_K_NEIGHBOURS,
    DEFAULT_MAX_JOIN_FRAMES,
    check_contacts,
    check_options,
    synthesize,
)

__all__ = ["restyle", "transfer_style"]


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

    `segment_input` (step 1) followed by `synthesize` (steps 2-6) for the one target.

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
    min_ratio, max_ratio, transition_penalty, use_medoids, prefilter
        Segmentation options, as `app.style.transfer.segmenting.segment_input` documents
        them (``max_ratio`` defaults to `DEFAULT_MAX_RATIO`, 3.0).
    k_neighbours, timing, join_frames, max_join_frames, join_share, match_threshold, \
clean_feet, contacts, n_alpha, extrapolation_penalty, clip_to_reach, reach_tolerance
        Synthesis options, as `app.style.transfer.synthesis.synthesize` documents them
        (K defaults to every fragment of the matched content, `DEFAULT_K_NEIGHBOURS`).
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
    check_options(timing, k_neighbours, join_frames, max_join_frames)
    if (target is None) == (keyframes is None):
        raise ShapeError("give exactly one of target and keyframes")
    check_contacts(contacts)
    segmented = segment_input(
        Y, database, target=target, keyframes=keyframes, min_ratio=min_ratio,
        max_ratio=max_ratio, transition_penalty=transition_penalty, use_medoids=use_medoids,
        prefilter=prefilter, progress=progress,
    )  # fmt: skip
    return synthesize(
        segmented, model, target, keyframes=keyframes, k_neighbours=k_neighbours,
        timing=timing, join_frames=join_frames, max_join_frames=max_join_frames,
        join_share=join_share, match_threshold=match_threshold, clean_feet=clean_feet,
        contacts=contacts, n_alpha=n_alpha, extrapolation_penalty=extrapolation_penalty,
        clip_to_reach=clip_to_reach, reach_tolerance=reach_tolerance, progress=progress,
    )  # fmt: skip
