"""The transfer database (sec. 7): the fragments a transfer segments against and blends.

`build_database` validates the fragments and precomputes what every transfer needs: pose
arrays in shared joint charts, content features (under a learned content metric when the
fragments come with content labels), the SSD matrices for matching and for choosing
content-neighbours. `database_from_table` is the one place that turns the fragments an
adapter loaded (the service from its tables, the offline CLI from a DATASET folder) into a
database: unlabelled fragments are left out, action names become content labels only when
every fragment has one.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from app.motion import pose as pose_mod
from app.motion.content_metric import can_learn, learn_content_metric
from app.motion.dtw import ssd_matrix, ssd_path
from app.motion.dtw_neighbours import NeighbourData, prepare_neighbours
from app.motion.errors import ShapeError, SkeletonMismatch
from app.motion.skeleton import Motion
from app.motion.template_filter import TemplateIndex, build_index

__all__ = [
    "MAX_CANDIDATES",
    "MIN_CANDIDATES",
    "THRESHOLD_FACTOR",
    "FragmentTable",
    "TransferDatabase",
    "build_database",
    "database_from_table",
]

#: Default matching threshold: this factor times the 90th percentile of the database's
#: K-th-neighbour SSDs (see `TransferDatabase.default_threshold`).
THRESHOLD_FACTOR = 2.0
#: Default candidate set of a snippet (`TransferDatabase.candidate_count`): every fragment
#: of its matched fragment's content, at least ``MIN_CANDIDATES`` (filled by SSD from other
#: contents, and the whole count without content labels) and at most ``MAX_CANDIDATES``
#: (eq. 12 searches K (K - 1) ordered pairs). Measured on whole held-out Bandai takes sent
#: towards the rating of the same content by each of 12 database styles (bench_transfer
#: (c)): K = 5 left the target style's own fragment out of most candidate sets (output
#: closer than the input in 79 %, 0.57 x its distance); all 12 of the content, 94 %, 0.20 x.
MIN_CANDIDATES = 5
MAX_CANDIDATES = 16
#: Content neighbours per fragment that the segmentation prefilter refines with
#: (`TransferDatabase.segment_neighbours`).
SEGMENT_NEIGHBOURS = 10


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
        (`app.motion.charts.joint_charts`). Matching, blending and join smoothing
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

    @cached_property
    def template_index(self) -> TemplateIndex:
        """Summaries of the fragments' features for the segmentation prefilter
        (`app.motion.template_filter`), built on first use."""
        return build_index(self.features)

    @cached_property
    def segment_neighbours(self) -> np.ndarray:
        """(N, K) each fragment's `SEGMENT_NEIGHBOURS` nearest others by ``ssd`` (ties by
        index), with which the segmentation prefilter refines its candidates."""
        n = self.n_fragments
        k = max(1, min(SEGMENT_NEIGHBOURS, n - 1))
        S = np.asarray(self.ssd, dtype=np.float64) + np.diag(np.full(n, np.inf))
        return np.argsort(S, axis=1, kind="stable")[:, :k]

    @cached_property
    def segment_search(self) -> NeighbourData:
        """The fragments' features prepared for the exact SSD search with which the
        segmentation prefilter asks for the best fragments of each snippet."""
        return prepare_neighbours(self.features)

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

    def candidate_count(self, i: int) -> int:
        """Default K for fragment ``i``: the number of fragments of its content, clamped to
        [``MIN_CANDIDATES``, ``MAX_CANDIDATES``] (``MIN_CANDIDATES`` without content
        labels), never more than the database holds."""
        own = self.contents.count(self.contents[i]) if self.contents else 0
        return min(self.n_fragments, max(MIN_CANDIDATES, min(own, MAX_CANDIDATES)))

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
    sig = _check_fragments(motions)
    N = len(motions)
    E, C, ids = _check_labels(N, effort, coefficients, ids)
    from app.motion.charts import joint_charts, to_chart

    raw = [pose_mod.encode(m) for m in motions]
    charts = joint_charts(raw)
    poses = [to_chart(P, charts) for P in raw]
    feats, metric, contents = _matching_features(
        [pose_mod.content_features(P) for P in poses], content_labels, ssd_matrix_
    )
    S = _given_or_computed(ssd_matrix_, "ssd matrix", N, lambda: ssd_matrix(feats))
    from app.motion.clustering import matching_features

    NS = _given_or_computed(
        neighbour_ssd, "neighbour_ssd", N, lambda: ssd_matrix(matching_features(raw))
    )
    med = tuple(int(i) for i in medoids) if medoids is not None else ()
    if any(not 0 <= i < N for i in med):
        raise ShapeError(f"medoids must index fragments 0..{N - 1}")
    return TransferDatabase(
        list(motions), E, C, ids, S, poses, feats, charts, NS, sig, med,
        metric=metric, contents=contents,
    )


def _check_fragments(motions: list) -> str:
    """Refuse fewer than two fragments, or fragments on different skeletons or frame rates;
    return the skeleton signature."""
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
    return sig


def _check_labels(N: int, effort, coefficients, ids):
    """Effort (N, 3) and coefficients (N, k) as finite float64, and N ids (default 0..N-1)."""
    E = np.asarray(effort, dtype=np.float64)
    C = np.asarray(coefficients, dtype=np.float64)
    if E.shape != (N, 3) or not np.isfinite(E).all():
        raise ShapeError(f"effort must be finite with shape ({N}, 3), got {E.shape}")
    if C.ndim != 2 or C.shape[0] != N or not np.isfinite(C).all():
        raise ShapeError(f"coefficients must be finite with shape ({N}, k), got {C.shape}")
    ids = list(range(N)) if ids is None else list(ids)
    if len(ids) != N:
        raise ShapeError(f"ids must have {N} entries, got {len(ids)}")
    return E, C, ids


def _matching_features(feats: list, content_labels, ssd_matrix_):
    """The features fragments are matched by, the learned metric (or None), the contents.

    With content labels that can teach a metric (`can_learn`) the features are mapped
    through the metric learned from them; a precomputed SSD matrix is then refused, as it
    is not on those features.
    """
    N = len(feats)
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
    return feats, metric, contents


def _given_or_computed(given, name: str, N: int, compute) -> np.ndarray:
    """A given (N, N) SSD matrix as float64 (its shape checked), else ``compute()``."""
    if given is None:
        return np.asarray(compute(), dtype=np.float64)
    S = np.asarray(given, dtype=np.float64)
    if S.shape != (N, N):
        raise ShapeError(f"{name} must have shape ({N}, {N}), got {S.shape}")
    return S


@dataclass(frozen=True)
class FragmentTable:
    """The candidate database fragments as an adapter loaded them (plain arrays).

    Attributes
    ----------
    motions : list of Motion
    effort : (N, 3) float64
        Effort labels; a row with a NaN is an unlabelled fragment, left out.
    coefficients : (N, k) float64
        PCA content coefficients in the style model's basis.
    ids : list
        Fragment ids for reports.
    actions : list of str or None
        Action (content) name of each fragment, None when it has none.
    neighbour_ssd : (N, N) float64, optional
        Stored matching SSDs to choose content-neighbours by.
    medoids : sequence of int, optional
        Indices of cluster representatives.
    """

    motions: list
    effort: np.ndarray
    coefficients: np.ndarray
    ids: list
    actions: list = field(default_factory=list)
    neighbour_ssd: np.ndarray | None = None
    medoids: Sequence[int] | None = None


def database_from_table(table: FragmentTable) -> TransferDatabase:
    """The `TransferDatabase` of the labelled fragments of ``table``.

    Fragments whose Effort has a NaN are left out (with their rows and columns of
    ``neighbour_ssd`` and their medoid flags). The action names are the content labels
    (a learned content metric, neighbours from the own content first) only when every
    kept fragment has one; otherwise the features are used as they are.

    Raises
    ------
    ShapeError
        Fewer than 2 labelled fragments, or arrays without one row per fragment.
    """
    N = len(table.motions)
    E = np.asarray(table.effort, dtype=np.float64)
    if E.shape != (N, 3):
        raise ShapeError(f"effort must have shape ({N}, 3), got {E.shape}")
    actions = list(table.actions) if table.actions else [None] * N
    if len(actions) != N or len(table.ids) != N:
        raise ShapeError(f"need one id and one action per fragment ({N})")
    keep = np.flatnonzero(np.isfinite(E).all(axis=1))
    if keep.size < 2:
        raise ShapeError(
            f"need at least 2 labelled fragments for transfer, got {keep.size} of {N}"
        )
    kept_actions = [actions[k] for k in keep]
    named = all(isinstance(a, str) and a.strip() for a in kept_actions)
    NS = None
    if table.neighbour_ssd is not None:
        NS = np.asarray(table.neighbour_ssd, dtype=np.float64)[np.ix_(keep, keep)]
    medoids = None
    if table.medoids:
        pos = {int(k): n for n, k in enumerate(keep)}
        medoids = [pos[int(m)] for m in table.medoids if int(m) in pos] or None
    return build_database(
        [table.motions[k] for k in keep],
        E[keep],
        np.asarray(table.coefficients, dtype=np.float64)[keep],
        ids=[table.ids[k] for k in keep],
        neighbour_ssd=NS,
        medoids=medoids,
        content_labels=kept_actions if named else None,
    )
