"""Style transfer by piecewise synthesis (paper sec. 7).

Given an input motion ``Y`` in an unknown style and a target Effort ``e_bar``:

1. **Segmentation** (sec. 7.1, eq. 8-11): `app.motion.segmentation.segment` aligns the
   content features of ``Y`` against a concatenation of database fragments, giving
   snippets ``[Y_1 .. Y_N]`` matched to fragments ``[X_1 .. X_N]``.
2. **Neighbours** (sec. 7.2): for each ``X_n`` its K content-neighbours, the fragments
   with the smallest SSD (eq. 3) to ``X_n`` (``X_n`` itself included).
3. **Search** (eq. 12): `app.style.inversion.invert_style` finds the pair ``(k*, l*)`` in
   the cluster and ``alpha*`` whose predicted Effort is closest to the snippet's target.
4. **Synthesis**: the space-time interpolation of the pair with ``alpha*`` replaces the
   snippet. *Timing*: by default (``timing="blend"``, as in the paper) each piece keeps
   the blend's own timing, so the output length may differ from the input's (a slower
   style makes a longer output); ``timing="input"`` resamples each piece to its snippet's
   duration so the output lines up frame for frame with the input.
5. **Joins**: pieces are concatenated as pose arrays (`app.motion.pose`, joint columns in
   the database's joint charts, see `TransferDatabase.charts`). The pose array
   stores the body root as per-frame displacement and heading change, so decoding the
   whole concatenation once carries the root position and heading on continuously (the
   figure never teleports or turns on the spot). Across each join the remaining jump of
   the joint rotations and root height is spread over frames on each side (half of the
   jump removed from each side, raised-cosine falloff), and so are the root velocity
   columns. The spread is at least ``join_frames`` frames, more when the jump is large
   compared to how fast the pieces move (so the blended frames move no faster than the
   motion around them), at most ``max_join_frames`` and half of each piece.
6. **Feet**: foot contacts are detected on the synthesized motion and the feet are pinned
   during contacts with two-bone leg IK (`app.motion.ik.remove_foot_skating`).

Everything is reported (`TransferReport`): per snippet the input frame range, matched
fragment, pair, alpha, predicted Effort, target, distance, content SSD to the input
snippet and whether that SSD exceeds the matching threshold (inputs far from everything
in the database are flagged and logged as a warning, never silently mangled); for the
whole output the frame-weighted predicted Effort, the join speed ratio, and foot skating
before and after the clean-up.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from app.motion import pose as pose_mod
from app.motion.content_metric import can_learn, learn_content_metric
from app.motion.dtw import ssd, ssd_matrix, ssd_path
from app.motion.errors import MotionError, ShapeError, SkeletonMismatch
from app.motion.kinematics import forward_kinematics
from app.motion.segmentation import DEFAULT_MIN_RATIO, segment
from app.motion.skeleton import Motion
from app.style.inversion import invert_style

log = logging.getLogger(__name__)

__all__ = [
    "DEFAULT_K_NEIGHBOURS",
    "DEFAULT_JOIN_FRAMES",
    "DEFAULT_MAX_RATIO",
    "TIMINGS",
    "TransferDatabase",
    "SnippetReport",
    "TransferReport",
    "TransferResult",
    "build_database",
    "interpolate_keyframes",
    "map_contacts",
    "detect_contacts",
    "transfer_style",
]

DEFAULT_K_NEIGHBOURS = 5
DEFAULT_JOIN_FRAMES = 6
DEFAULT_MAX_JOIN_FRAMES = 30
#: Longest input snippet relative to its matched fragment. A style changes a clip's
#: duration far more than a time warp of the same take: Bandai's bye lasts 110 frames in
#: the normal and angry takes and 328 in the feminine one. Measured on whole bow, bye and
#: guide clips of each of the 12 styles held out of the database (two orders, 24 inputs):
#: 3.0 gets 13 content sequences and 5 sets of boundaries (within 2 frames) right, the
#: segmentation default of 2.0 12 and 4; 4.0 or no bound gives the same as 3.0.
DEFAULT_MAX_RATIO = 3.0
TIMINGS = ("blend", "input")
CONTACT_SOURCES = ("output", "input")
#: Default matching threshold: this factor times the 90th percentile of the database's
#: K-th-neighbour SSDs (see `TransferDatabase.default_threshold`).
THRESHOLD_FACTOR = 2.0

Progress = Callable[[float, str], None]


@dataclass
class TransferDatabase:
    """Database fragments prepared for transfer.

    Attributes
    ----------
    motions : list of Motion
        The fragments, all on one skeleton (signature) and frame rate.
    effort : (N, 3) float64
        Their Effort labels (flow, weight, time).
    coefficients : (N, k) float64
        PCA content coefficients ``c_i`` of each fragment, in the basis the style model
        was trained with (`app.style.features.ContentBasis.transform`).
    ids : list
        Fragment identifiers used in reports (default ``0..N-1``).
    ssd : (N, N) float64
        Normalised SSD matrix (`app.motion.dtw.ssd_matrix`, eq. 3) between the
        fragments' ``features``: the scale of the input snippets' content SSDs, used for
        the matching threshold.
    neighbour_ssd : (N, N) float64 or None
        SSD matrix the content-neighbours are chosen by: by default on
        `app.motion.clustering.matching_features` (each fragment's mean posture removed
        and its amplitude normalised, so a style's posture offset does not hide the
        content; about 0.7 content purity on Bandai against 0.5 for raw features).
    poses : list of (F_i, D) pose arrays
        In the database's joint charts (see ``charts``).
    features : list of (F_i, 3J) content features of ``poses`` (times ``metric`` when set).
    metric : (3J, 3J) float64 or None
        Learned content metric (`app.motion.content_metric`) applied to the features of
        the database and of every input, when the fragments came with content labels.
    contents : tuple of str
        The fragments' content labels when given (empty otherwise); content-neighbours
        are taken from the fragment's own content first.
    charts : (J, 3, 3) float64
        Reference rotation of every joint over the whole database
        (`app.motion.interpolation.joint_charts`). Matching, blending and join smoothing
        all work on rotations relative to it, so a joint near 180 degrees (Bandai's upper
        legs) never sits on two exponential-map branches in two fragments.
    """

    motions: list[Motion]
    effort: np.ndarray
    coefficients: np.ndarray
    ids: list
    ssd: np.ndarray
    poses: list[np.ndarray]
    features: list[np.ndarray]
    charts: np.ndarray | None = None
    neighbour_ssd: np.ndarray | None = None
    signature: str = ""
    medoids: tuple[int, ...] = field(default=())
    metric: np.ndarray | None = None
    contents: tuple[str, ...] = field(default=())
    _paths: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def n_fragments(self) -> int:
        return len(self.motions)

    def neighbours(self, i: int, k: int) -> np.ndarray:
        """The ``k`` content-neighbours of fragment ``i`` by SSD (eq. 3), ``i`` first.

        Uses ``neighbour_ssd`` when set, else ``ssd``. With ``contents``, fragments of
        ``i``'s own content come first (by SSD), then the others: a blend of two actions
        keeps neither.
        """
        k = max(1, min(int(k), self.n_fragments))
        S = self.ssd if self.neighbour_ssd is None else self.neighbour_ssd
        d = S[i].copy()
        d[i] = -np.inf
        if not self.contents:
            return np.argsort(d, kind="stable")[:k]
        other = np.array([c != self.contents[i] for c in self.contents])
        return np.lexsort((d, other))[:k]

    def path(self, i: int, j: int) -> np.ndarray:
        """Optimal eq. 3 alignment (L, 2) of fragments ``i`` and ``j`` on content features."""
        key = (int(i), int(j))
        if key not in self._paths:
            self._paths[key] = ssd_path(self.features[i], self.features[j])[1]
        return self._paths[key]

    def default_threshold(self, k: int) -> float:
        """``THRESHOLD_FACTOR`` times the 90th percentile of K-th-neighbour SSDs."""
        n = self.n_fragments
        if n < 2:
            return np.inf
        kk = max(1, min(int(k), n) - 1)
        d = np.sort(self.ssd + np.diag(np.full(n, np.inf)), axis=1)[:, kk - 1]
        return float(THRESHOLD_FACTOR * np.percentile(d, 90))


def build_database(
    motions: Sequence[Motion],
    effort,
    coefficients,
    *,
    ids: Sequence | None = None,
    ssd_matrix_: np.ndarray | None = None,
    neighbour_ssd: np.ndarray | None = None,
    medoids: Sequence[int] | None = None,
    content_labels: Sequence | None = None,
) -> TransferDatabase:
    """Validate fragments and precompute their pose arrays, features and SSD matrix.

    Parameters
    ----------
    motions : sequence of Motion
        Fragments on one skeleton and frame rate.
    effort : (N, 3) array_like
        Effort labels.
    coefficients : (N, k) array_like
        PCA content coefficients in the style model's basis.
    ids : sequence, optional
        Fragment ids for reports.
    ssd_matrix_ : (N, N) array_like, optional
        Precomputed normalised SSD matrix; computed when omitted from the content
        features in the database's joint charts (the features the input is segmented
        with, so content SSDs of input snippets and the threshold are comparable).
    neighbour_ssd : (N, N) array_like, optional
        SSD matrix to choose content-neighbours by (see `TransferDatabase`).
    medoids : sequence of int, optional
        Cluster representatives to segment against (`transfer_style(use_medoids=True)`).
    content_labels : sequence, optional
        One content label per fragment (its action name). When they name at least two
        contents, one of them at least twice, a content metric is learned from them
        (`app.motion.content_metric`) and matching and segmentation use it; otherwise
        the features are used as they are. Content-neighbours come from a fragment's
        own content first either way.

    Raises
    ------
    SkeletonMismatch
        If fragments are on different skeletons or frame rates.
    ShapeError
        If the label arrays do not have one row per fragment.
    """
    motions = list(motions)
    if len(motions) < 2:
        raise ShapeError(f"a transfer database needs at least 2 fragments, got {len(motions)}")
    sig = motions[0].skeleton.signature()
    ft = motions[0].frame_time
    for i, m in enumerate(motions):
        if not isinstance(m, Motion):
            raise ShapeError(f"fragment {i} is a {type(m).__name__}, not a Motion")
        if m.skeleton.signature() != sig:
            raise SkeletonMismatch(f"fragment {i} is on a different skeleton than fragment 0")
        if abs(m.frame_time - ft) > 1e-6 * ft:
            raise SkeletonMismatch(
                f"fragment {i} has frame time {m.frame_time}, fragment 0 has {ft}"
            )
    N = len(motions)
    E = np.asarray(effort, dtype=np.float64)
    C = np.asarray(coefficients, dtype=np.float64)
    if E.shape != (N, 3) or not np.isfinite(E).all():
        raise ShapeError(f"effort must be finite with shape ({N}, 3), got {E.shape}")
    if C.ndim != 2 or C.shape[0] != N or not np.isfinite(C).all():
        raise ShapeError(f"coefficients must be finite with shape ({N}, k), got {C.shape}")
    ids = list(range(N)) if ids is None else list(ids)
    if len(ids) != N:
        raise ShapeError(f"ids must have {N} entries, got {len(ids)}")
    from app.motion.interpolation import joint_charts, to_chart

    raw = [pose_mod.encode(m) for m in motions]
    charts = joint_charts(raw)
    poses = [to_chart(P, charts) for P in raw]
    feats = [pose_mod.content_features(P) for P in poses]
    metric = None
    contents: tuple[str, ...] = ()
    if content_labels is not None:
        labels = list(content_labels)
        if len(labels) != N:
            raise ShapeError(f"content_labels must have {N} entries, got {len(labels)}")
        contents = tuple(str(c) for c in labels)
        if can_learn(labels):
            if ssd_matrix_ is not None:
                raise ShapeError("give ssd_matrix_ or content_labels, not both: a precomputed "
                                 "matrix is not on the learned metric's features")
            metric = learn_content_metric(feats, labels)
            feats = [np.ascontiguousarray(X @ metric) for X in feats]
    if ssd_matrix_ is None:
        S = np.asarray(ssd_matrix(feats), dtype=np.float64)
    else:
        S = np.asarray(ssd_matrix_, dtype=np.float64)
        if S.shape != (N, N):
            raise ShapeError(f"ssd matrix must have shape ({N}, {N}), got {S.shape}")
    if neighbour_ssd is None:
        from app.motion.clustering import matching_features

        NS = np.asarray(ssd_matrix(matching_features(raw)), dtype=np.float64)
    else:
        NS = np.asarray(neighbour_ssd, dtype=np.float64)
        if NS.shape != (N, N):
            raise ShapeError(f"neighbour_ssd must have shape ({N}, {N}), got {NS.shape}")
    med = tuple(int(i) for i in medoids) if medoids is not None else ()
    if any(not 0 <= i < N for i in med):
        raise ShapeError(f"medoids must index fragments 0..{N - 1}")
    return TransferDatabase(
        list(motions), E, C, ids, S, poses, feats, charts, NS, sig, med,
        metric=metric, contents=contents,
    )


@dataclass(frozen=True)
class SnippetReport:
    """What happened to one input snippet; see the module notes."""

    input_start: int
    input_end: int
    fragment: object
    pair: tuple
    alpha: float
    predicted: tuple[float, float, float]
    target: tuple[float, float, float]
    distance: float
    content_ssd: float
    far: bool
    output_start: int
    output_end: int

    def to_dict(self) -> dict:
        return {
            "input_start": self.input_start,
            "input_end": self.input_end,
            "fragment": self.fragment,
            "pair": list(self.pair),
            "alpha": self.alpha,
            "predicted": dict(zip(("flow", "weight", "time"), self.predicted, strict=True)),
            "target": dict(zip(("flow", "weight", "time"), self.target, strict=True)),
            "distance": self.distance,
            "content_ssd": self.content_ssd,
            "far": self.far,
            "output_start": self.output_start,
            "output_end": self.output_end,
        }


@dataclass(frozen=True)
class TransferReport:
    """Report of a transfer (JSON-ready through `to_dict`)."""

    snippets: list[SnippetReport]
    predicted: tuple[float, float, float]
    output_frames: int
    input_frames: int
    timing: str
    join_speed_ratio: float
    foot_skating_before: float
    foot_skating_after: float
    match_threshold: float
    warnings: list[str]
    timings_s: dict[str, float]

    def to_dict(self) -> dict:
        return {
            "snippets": [s.to_dict() for s in self.snippets],
            "predicted": dict(zip(("flow", "weight", "time"), self.predicted, strict=True)),
            "output_frames": self.output_frames,
            "input_frames": self.input_frames,
            "timing": self.timing,
            "join_speed_ratio": self.join_speed_ratio,
            "foot_skating": {"before": self.foot_skating_before, "after": self.foot_skating_after},
            "match_threshold": self.match_threshold,
            "warnings": list(self.warnings),
            "timings_s": dict(self.timings_s),
        }


@dataclass(frozen=True)
class TransferResult:
    motion: Motion
    report: TransferReport


def interpolate_keyframes(keyframes, times) -> np.ndarray:
    """Effort targets at ``times`` (s) from keyframes ``[(time_s, (flow, weight, time)), ...]``.

    Linear interpolation between keyframes, constant before the first and after the last.

    Returns
    -------
    (n, 3) float64
    """
    try:
        kf = sorted(
            ((float(t), np.asarray(e, dtype=np.float64)) for t, e in keyframes), key=lambda x: x[0]
        )
    except (TypeError, ValueError) as exc:
        raise ShapeError(
            f"keyframes must be [(time_s, (flow, weight, time)), ...]: {exc}"
        ) from None
    if not kf:
        raise ShapeError("keyframes must not be empty")
    for t, e in kf:
        if not np.isfinite(t) or e.shape != (3,) or not np.isfinite(e).all():
            raise ShapeError(f"keyframe at {t} s must have a finite time and 3 finite values")
    ts = np.array([t for t, _ in kf])
    if np.any(np.diff(ts) <= 0):
        raise ShapeError("keyframe times must be distinct")
    es = np.stack([e for _, e in kf])
    x = np.atleast_1d(np.asarray(times, dtype=np.float64))
    return np.stack([np.interp(x, ts, es[:, f]) for f in range(3)], axis=1)


def _rate_columns(J: int) -> slice:
    """Pose-array columns holding per-frame root increments (dx, dz, dyaw)."""
    return slice(3 * J + 1, 3 * J + 4)


def _resample_pose(P: np.ndarray, n: int, J: int) -> np.ndarray:
    """Resample a pose array to ``n`` frames (root increments rescaled)."""
    from app.motion.interpolation import resample

    if P.shape[0] == n:
        return P.copy()
    return np.asarray(resample(P, n, rate_columns=_rate_columns(J)), dtype=np.float64)


def _falloff(n: int) -> np.ndarray:
    """Weights (n,) from 1 (at the join) to 0 (n frames away), raised cosine."""
    d = np.arange(n)
    return 0.5 * (1.0 + np.cos(np.pi * (d + 0.5) / n))


def _join_width(P: np.ndarray, j: int, lo: int, hi: int, cols: np.ndarray) -> int:
    """Frames per side needed so the spread jump at join ``j`` moves no faster than the
    pieces around it (peak step of a raised-cosine spread of half the jump over ``n``
    frames is about ``0.8 * |jump| / n``); between ``lo`` and ``hi``."""
    if hi <= lo:
        return hi
    jump = np.linalg.norm(P[j, cols] - P[j - 1, cols])
    around = P[max(0, j - 2 * hi) : min(len(P), j + 2 * hi), cols]
    steps = np.linalg.norm(np.diff(around, axis=0), axis=1)
    steps = (
        np.delete(steps, min(len(steps) - 1, j - max(0, j - 2 * hi) - 1))
        if steps.size > 1
        else steps
    )
    ref = float(np.percentile(steps, 90)) if steps.size else 0.0
    if ref <= 0:
        return hi
    return int(np.clip(np.ceil(0.8 * jump / ref), lo, hi))


def _smooth_joins(
    P: np.ndarray, starts: np.ndarray, width: int, max_width: int, J: int
) -> tuple[np.ndarray, list[int]]:
    """Spread the jump at each join over both sides; returns the array and the widths.

    ``starts`` are the first frames of the pieces plus the total length. Each join gets
    at least ``width`` frames per side, more (up to ``max_width`` and half of each
    neighbouring piece) when the jump is large compared to the motion around it.
    """
    P = P.copy()
    F = P.shape[0]
    cols = np.r_[0 : 3 * J + 1]  # joint rotations and root height
    vel = np.r_[3 * J + 1 : 3 * J + 4]  # root dx, dz, dyaw
    widths = []
    for n in range(1, len(starts) - 1):
        j = int(starts[n])
        left_len = j - int(starts[n - 1])
        right_len = int(starts[n + 1]) - j
        cap = max(0, min(max_width, left_len // 2, right_len // 2))
        if width == 0 or cap == 0:
            widths.append(0)
            continue
        w = _join_width(P, j, min(width, cap), cap, cols)
        widths.append(w)
        if w == 0 or j <= 0 or j >= F:
            continue
        # remove half of the jump (beyond the local slope) from each side
        for c, use_slope in ((cols, True), (vel, False)):
            left = P[j - 1, c]
            right = P[j, c]
            if use_slope and left_len > 1 and right_len > 1:
                left = left + 0.5 * (P[j - 1, c] - P[j - 2, c])
                right = right - 0.5 * (P[j + 1, c] - P[j, c])
            jump = right - left
            fall = _falloff(w)
            P[j - w : j, c] += 0.5 * fall[::-1, None] * jump
            P[j : j + w, c] -= 0.5 * fall[:, None] * jump
    return P, widths


def _joint_speeds(motion: Motion) -> np.ndarray:
    """Largest joint speed (F-1,) between consecutive frames, file units per frame."""
    p = forward_kinematics(motion)
    return np.linalg.norm(np.diff(p, axis=0), axis=-1).max(axis=1)


def _join_speed_ratio(speeds: np.ndarray, joins: list[int], widths: list[int]) -> float:
    """Largest speed within a join's blend window / largest speed elsewhere."""
    n = speeds.size
    if n == 0 or not joins:
        return 0.0
    near = np.zeros(n, dtype=bool)
    for j, w in zip(joins, widths, strict=True):
        w = max(1, w)
        near[max(0, j - 1 - w) : min(n, j + w)] = True
    inside = speeds[~near]
    at = speeds[near]
    if at.size == 0:
        return 0.0
    if inside.size == 0 or inside.max() <= 0:
        return float("inf") if at.max() > 0 else 0.0
    return float(at.max() / inside.max())


def detect_contacts(motion: Motion) -> tuple[tuple[int, ...], np.ndarray]:
    """Foot joints and their contact flags (F, K) with `app.motion.quality`'s defaults."""
    from app.motion import quality

    p = forward_kinematics(motion)
    feet = quality.foot_joints(motion.skeleton, p)
    scale = quality.figure_scale(motion, p, feet)
    contacts = quality.foot_contacts(
        p,
        feet,
        motion.fps,
        height_tolerance=quality.HEIGHT_TOLERANCE_FRACTION * scale,
        speed_limit=quality.SPEED_LIMIT_FRACTION_PER_S * scale,
    )
    return feet, contacts


def skating_speed(motion: Motion, feet, contacts) -> float:
    """Mean horizontal foot speed over all contact frames (units/s; 0 without contacts)."""
    from app.motion import quality

    c = np.asarray(contacts, dtype=bool)
    if c.size == 0 or not c.any():
        return 0.0
    per_foot = quality.foot_skating(forward_kinematics(motion), feet, c, motion.fps)
    n = c.sum(axis=0)
    ok = n > 0
    return float((per_foot[ok] * n[ok]).sum() / n[ok].sum())


def map_contacts(
    contacts: np.ndarray, input_ranges: list[tuple[int, int]], output_ranges: list[tuple[int, int]]
) -> np.ndarray:
    """Input contact flags (T, K) carried to the output's frames, snippet by snippet.

    Output frame ``k`` of a piece covering input frames ``[a, b)`` takes the flags of
    input frame ``a + (k - o0) * (b - a - 1) / (o1 - o0 - 1)`` (rounded): each piece's
    time line is mapped linearly onto its snippet's.
    """
    n_out = output_ranges[-1][1]
    out = np.zeros((n_out, contacts.shape[1]), dtype=bool)
    for (a, b), (o0, o1) in zip(input_ranges, output_ranges, strict=True):
        n = o1 - o0
        src = np.full(n, float(a)) if n == 1 else np.linspace(a, b - 1, n)
        out[o0:o1] = contacts[np.rint(src).astype(np.int64)]
    return out


def _foot_cleanup(
    motion: Motion, contacts_from: tuple[tuple[int, ...], np.ndarray] | None = None
) -> tuple[Motion, float, float]:
    """Pin the feet during contacts and measure skating before/after.

    Contacts are detected on ``motion`` unless ``contacts_from`` gives ``(feet, flags)``.
    Each leg is pinned where its ankle joint is in contact (a toe-only contact, the heel
    lifting, is left free); legs whose ankle is not a foot joint use their other foot
    joints' flags.
    """
    from app.motion import ik

    feet, contacts = detect_contacts(motion) if contacts_from is None else contacts_from
    before = skating_speed(motion, feet, contacts)
    legs = ik.find_leg_chains(motion.skeleton)
    if not legs or not len(feet):
        log.warning("foot clean-up skipped: no legs or foot joints found")
        return motion, before, before
    per_leg = np.zeros((motion.n_frames, len(legs)), dtype=bool)
    parents = motion.skeleton.parents
    for n, leg in enumerate(legs):
        own = [k for k, j in enumerate(feet) if j == leg.ankle]
        if not own:
            own = []
            for k, j in enumerate(feet):
                while j >= 0 and j != leg.ankle:
                    j = int(parents[j])
                if j == leg.ankle:
                    own.append(k)
        if own:
            per_leg[:, n] = contacts[:, own].any(axis=1)
    fixed = ik.remove_foot_skating(motion, per_leg, legs=legs)
    after = skating_speed(fixed, feet, contacts)
    return fixed, before, after


def transfer_style(
    Y: Motion,
    database: TransferDatabase,
    model,
    target=None,
    *,
    keyframes=None,
    k_neighbours: int = DEFAULT_K_NEIGHBOURS,
    timing: str = "blend",
    join_frames: int = DEFAULT_JOIN_FRAMES,
    max_join_frames: int = DEFAULT_MAX_JOIN_FRAMES,
    min_ratio: float | None = DEFAULT_MIN_RATIO,
    max_ratio: float | None = DEFAULT_MAX_RATIO,
    transition_penalty: float = 0.0,
    use_medoids: bool = False,
    match_threshold: float | None = None,
    clean_feet: bool = True,
    contacts: str = "output",
    n_alpha: int = 31,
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
    target : (3,) array_like, optional
        One target Effort (flow, weight, time) for the whole input.
    keyframes : sequence of (time_s, (flow, weight, time)), optional
        Targets over the input's time line (seconds from its first frame), linearly
        interpolated; each snippet uses the value at its middle. Exactly one of
        ``target`` and ``keyframes`` must be given.
    k_neighbours : int
        K, the content-neighbours searched per snippet (>= 2).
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
        Alpha samples per pair in eq. 12.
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
    t_start = time.perf_counter()
    timings: dict[str, float] = {}

    def report_progress(fraction: float, message: str) -> None:
        if progress is not None:
            progress(float(min(1.0, max(0.0, fraction))), message)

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
    if timing not in TIMINGS:
        raise ShapeError(f"timing must be one of {TIMINGS}, got {timing!r}")
    if k_neighbours < 2:
        raise ShapeError(f"k_neighbours must be >= 2, got {k_neighbours}")
    if join_frames < 0 or max_join_frames < join_frames:
        raise ShapeError(
            f"need 0 <= join_frames <= max_join_frames, got {join_frames}, {max_join_frames}"
        )
    if (target is None) == (keyframes is None):
        raise ShapeError("give exactly one of target and keyframes")
    if target is not None:
        tgt = np.asarray(target, dtype=np.float64)
        if tgt.shape != (3,) or not np.isfinite(tgt).all():
            raise ShapeError(f"target must be 3 finite numbers (flow, weight, time), got {tgt}")
    if contacts not in CONTACT_SOURCES:
        raise ShapeError(f"contacts must be one of {CONTACT_SOURCES}, got {contacts!r}")
    if use_medoids and not database.medoids:
        raise ShapeError("use_medoids=True but the database has no medoids")

    # 1. segmentation
    from app.motion.interpolation import from_chart, space_time_interpolate, to_chart

    P_in = to_chart(pose_mod.encode(Y), database.charts)
    feats_in = pose_mod.content_features(P_in)
    if database.metric is not None:
        feats_in = np.ascontiguousarray(feats_in @ database.metric)
    J = Y.n_joints
    report_progress(0.02, "segmenting")
    t0 = time.perf_counter()
    warnings: list[str] = []
    seg_options = dict(
        transition_penalty=transition_penalty,
        candidates=database.medoids if use_medoids else None,
    )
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
    timings["segmentation"] = time.perf_counter() - t0
    report_progress(0.2, f"segmented into {len(seg.snippets)} snippets")

    mids = np.array([(s.input_start + s.input_end) / 2.0 * Y.frame_time for s in seg.snippets])
    if keyframes is not None:
        targets = interpolate_keyframes(keyframes, mids)
    else:
        targets = np.tile(tgt, (len(seg.snippets), 1))
    threshold = (
        database.default_threshold(k_neighbours)
        if match_threshold is None
        else float(match_threshold)
    )

    pieces: list[np.ndarray] = []
    reports: list[tuple] = []
    t_neigh = t_search = t_synth = 0.0

    n_snip = len(seg.snippets)
    for n, s in enumerate(seg.snippets):
        t0 = time.perf_counter()
        i = s.fragment
        content = float(ssd(feats_in[s.input_start : s.input_end], database.features[i]))
        neigh = database.neighbours(i, k_neighbours)
        t1 = time.perf_counter()
        inv = invert_style(
            model,
            targets[n],
            database.coefficients[neigh],
            database.effort[neigh],
            n_alpha=n_alpha,
        )
        t2 = time.perf_counter()
        a, b = int(neigh[inv.k]), int(neigh[inv.l])
        piece = np.asarray(
            space_time_interpolate(
                database.poses[a],
                database.poses[b],
                inv.alpha,
                path=database.path(a, b),
                rate_columns=_rate_columns(J),
            ),
            dtype=np.float64,
        )
        if timing == "input":
            piece = _resample_pose(piece, s.n_frames, J)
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
        reports.append((s, i, a, b, inv, content, far, targets[n]))
        report_progress(0.2 + 0.6 * (n + 1) / n_snip, f"synthesized snippet {n + 1}/{n_snip}")

    # 5. concatenation with smooth joins, decoded once
    t0 = time.perf_counter()
    lengths = [len(p) for p in pieces]
    starts = np.concatenate([[0], np.cumsum(lengths)])
    P = np.concatenate(pieces, axis=0)  # joint columns relative to the charts: small
    joins = [int(x) for x in starts[1:-1]]
    P, widths = _smooth_joins(P, starts, join_frames, max_join_frames, J)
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
        out, skate_before, skate_after = _foot_cleanup(out, given)
    elif given is not None:
        skate_before = skate_after = skating_speed(out, *given)
    else:
        skate_before = skate_after = skating_speed(out, *detect_contacts(out))
    timings["clean_up"] = time.perf_counter() - t0

    speeds = _joint_speeds(out)
    ratio = _join_speed_ratio(speeds, joins, widths)
    snippet_reports = []
    weights = []
    preds = []
    for (s, i, a, b, inv, content, far, tg), o0, o1 in zip(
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
                target=tuple(float(x) for x in tg),
                distance=float(inv.distance),
                content_ssd=content,
                far=bool(far),
                output_start=int(o0),
                output_end=int(o1),
            )
        )
        weights.append(int(o1 - o0))
        preds.append(inv.predicted)
    overall = np.average(np.asarray(preds), axis=0, weights=np.asarray(weights, float))
    timings["total"] = time.perf_counter() - t_start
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
        warnings=warnings,
        timings_s=timings,
    )
    report_progress(1.0, "done")
    return TransferResult(out, report)
