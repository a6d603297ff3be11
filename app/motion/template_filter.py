"""Which database fragments a long input can match: a prefilter of the templates of the
connected-word segmentation (`app.motion.segmentation`, paper eq. 8-11) for large
databases.

The segmentation's cost is linear in the input's length times the summed length of the
fragments it matches against, so against 20,000 fragments a minute of input costs about
4e9 DP cells and as many local costs. Most fragments cannot win anywhere: a snippet is
matched to a fragment whose *shape* is close to it. The prefilter slides windows of a few
lengths over the input (the fragments' 10th, 50th and 90th length percentiles, a quarter
of the shortest apart) and keeps, for every window, the ``per_window`` fragments whose
length-normalised summary (each sequence linearly resampled to `SUMMARY_FRAMES` frames)
is nearest the window's. The segmentation then runs on their union.

It is a heuristic, not a bound: a fragment whose summary is far from every window can
still be the DP's choice when time warping matters more than shape. Many of its misses
take a near-copy of the best fragment (the summary cannot tell which of two near-copies
the DP prefers), and a near-copy is a content neighbour by SSD.
`segment_prefiltered` therefore segments against the window candidates, then refines: it
segments again against the fragments the result used, their nearest neighbours by SSD (the
K-NN graph of `app.motion.dtw_neighbours`) and, with the database's search data, the
`SNIPPET_K` fragments of least SSD to each snippet of the result
(`app.motion.dtw_neighbours.nearest_fragments`, an exact search with the K-NN bounds). A
snippet's cost in the segmentation is exactly that SSD (eq. 8), so for fixed boundaries
those fragments are the best it can be matched to; the rounds go on until a result uses no
new fragment and no new snippet. It is still a heuristic: the optimum may place its
boundaries where no result before did. The bench (``bench.bench_segment_large``) measures
how often the result differs from the segmentation against every fragment.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from app.motion.dtw_neighbours import NeighbourData, nearest_fragments
from app.motion.errors import MotionError, ShapeError
from app.motion.resampling import summaries
from app.motion.segmentation import Segmentation, segment

__all__ = [
    "DEFAULT_PER_WINDOW",
    "REFINE_ROUNDS",
    "SNIPPET_K",
    "SUMMARY_FRAMES",
    "TemplateIndex",
    "build_index",
    "segment_prefiltered",
    "window_candidates",
]

#: Frames of the length-normalised summary of a sequence.
SUMMARY_FRAMES = 8
#: Fragments kept per input window.
DEFAULT_PER_WINDOW = 8
#: At most this many segmentations against the used fragments and their neighbours.
REFINE_ROUNDS = 4
#: Fragments of least SSD asked for each snippet of a result. 10 missed a pair of
#: fragments that the optimum uses where the result had placed its boundary 15 frames
#: away (60 s input, 20,000 generated fragments, ``bench.bench_segment_large``); 20 found
#: it.
SNIPPET_K = 20
#: Window-by-fragment distances are ranked in blocks of about this many values (16 MB).
WINDOW_BLOCK_VALUES = 2**21


@dataclass(frozen=True)
class TemplateIndex:
    """Summaries of a database's fragments (`build_index`).

    Attributes
    ----------
    summaries : (N, SUMMARY_FRAMES * D) array
    norms : (N,) array
        Squared norms of the summaries.
    lengths : (N,) int array
        Frames of each fragment.
    """

    summaries: np.ndarray
    norms: np.ndarray
    lengths: np.ndarray

    @property
    def n_fragments(self) -> int:
        return int(self.lengths.shape[0])


def build_index(fragments: Sequence[np.ndarray]) -> TemplateIndex:
    """The `TemplateIndex` of ``fragments`` (each (T_j, D)); O(N D) memory."""
    S = summaries(fragments, SUMMARY_FRAMES)
    lengths = np.array([len(f) for f in fragments], dtype=np.int64)
    return TemplateIndex(S, np.einsum("nd,nd->n", S, S), lengths)


def _windows(T: int, lengths: np.ndarray) -> list[tuple[int, int]]:
    sizes = sorted({int(max(2, min(T, round(q)))) for q in np.percentile(lengths, (10, 50, 90))})
    stride = max(1, sizes[0] // 4)
    out = []
    for L in sizes:
        starts = list(range(0, T - L + 1, stride))
        if not starts or starts[-1] != T - L:
            starts.append(T - L)
        out += [(a, a + L) for a in starts]
    return out


def window_candidates(
    Y: np.ndarray, index: TemplateIndex, *, per_window: int = DEFAULT_PER_WINDOW
) -> np.ndarray:
    """Sorted indices of the fragments nearest (by summary) some window of ``Y`` (T, D).

    Raises `ShapeError` if ``Y``'s width differs from the index's or ``per_window < 1``.
    """
    Y = np.asarray(Y, dtype=np.float64)
    if per_window < 1:
        raise ShapeError(f"per_window must be >= 1, got {per_window}")
    if Y.ndim != 2 or Y.shape[0] == 0 or Y.shape[1] * SUMMARY_FRAMES != index.summaries.shape[1]:
        raise ShapeError(
            f"Y must have shape (T >= 1, {index.summaries.shape[1] // SUMMARY_FRAMES}), "
            f"got {Y.shape}"
        )
    k = min(per_window, index.n_fragments)
    wins = _windows(Y.shape[0], index.lengths)
    if k == index.n_fragments:
        return np.arange(k, dtype=np.int64)
    W = summaries([Y[a:b] for a, b in wins], SUMMARY_FRAMES)
    rows = max(1, WINDOW_BLOCK_VALUES // index.n_fragments)
    near = []
    for r in range(0, len(W), rows):
        # squared distances up to the windows' own norms, which do not change the ranking
        d = index.norms[None, :] - 2.0 * (W[r : r + rows] @ index.summaries.T)
        near.append(np.argpartition(d, k - 1, axis=1)[:, :k].ravel())
    return np.unique(np.concatenate(near))


def segment_prefiltered(
    Y: np.ndarray,
    fragments: Sequence[np.ndarray],
    index: TemplateIndex,
    neighbours: np.ndarray | None = None,
    *,
    search: NeighbourData | None = None,
    per_window: int = DEFAULT_PER_WINDOW,
    rounds: int = REFINE_ROUNDS,
    snippet_k: int = SNIPPET_K,
    **options,
) -> Segmentation:
    """`app.motion.segmentation.segment` of ``Y`` against the prefilter's fragments.

    First against `window_candidates`; then up to ``rounds`` times against the fragments
    the result used together with

    * their ``neighbours`` when given ((N, K), each fragment's nearest fragments by SSD on
      the same features, e.g. ``ssd_neighbours(fragments, K)[0]``);
    * with ``search`` (``dtw_neighbours.prepare_neighbours(fragments)``), the
      ``snippet_k`` fragments of least raw SSD to each snippet of every result so far.

    A round's result is kept when it costs no more than the one before (``total_cost``),
    and the rounds stop when it uses no fragment outside the set it was refined from and
    no snippet that was not asked about, or is not kept. ``options`` are `segment`'s (not
    ``candidates``). The result's ``candidates`` are those of the kept segmentation.

    Raises as `segment` does on the first segmentation; also `ShapeError` if
    ``neighbours`` is not an (N, K) array of fragment indices, ``search`` holds another
    number of fragments, ``rounds < 0`` or ``snippet_k < 1``.
    """
    if "candidates" in options:
        raise ShapeError("segment_prefiltered chooses the candidates; do not pass them")
    if int(rounds) != rounds or rounds < 0:
        raise ShapeError(f"rounds must be an integer >= 0, got {rounds!r}")
    if int(snippet_k) != snippet_k or snippet_k < 1:
        raise ShapeError(f"snippet_k must be an integer >= 1, got {snippet_k!r}")
    N = index.n_fragments
    if neighbours is not None:
        neighbours = np.asarray(neighbours)
        if (neighbours.ndim != 2 or neighbours.shape[0] != N
                or not np.issubdtype(neighbours.dtype, np.integer)
                or (neighbours.size and (neighbours.min() < 0 or neighbours.max() >= N))):
            raise ShapeError(f"neighbours must be an ({N}, K) array of fragment indices")
    if search is not None and search.n != N:
        raise ShapeError(f"search holds {search.n} fragments, the index {N}")
    seg = segment(Y, fragments, candidates=window_candidates(Y, index, per_window=per_window),
                  **options)
    Y = np.asarray(Y, dtype=np.float64)
    asked: dict[tuple[int, int], np.ndarray] = {}  # snippet -> its fragments of least SSD
    refine = neighbours is not None or search is not None
    for _ in range(int(rounds) if refine else 0):
        used = np.unique(seg.fragments)
        if search is not None:
            _ask(Y, seg, search, min(int(snippet_k), N), asked)
        around = np.unique(np.concatenate(
            [used]
            + ([neighbours[used].ravel()] if neighbours is not None else [])
            + list(asked.values())
        ))
        try:
            again = segment(Y, fragments, candidates=around, **options)
        except MotionError:  # the length bounds' heuristic found nothing in the smaller set
            break
        if again.total_cost > seg.total_cost:
            break
        seg = again
        if np.isin(again.fragments, used).all() and (
            search is None or all(_span(s) in asked for s in again.snippets)
        ):
            break
    return seg


def _span(snippet) -> tuple[int, int]:
    return snippet.input_start, snippet.input_end


def _ask(Y: np.ndarray, seg: Segmentation, search: NeighbourData, k: int,
         asked: dict[tuple[int, int], np.ndarray]) -> None:
    """Add to ``asked`` the ``k`` fragments of least raw SSD to each snippet of ``seg`` not
    asked about before."""
    new = list(dict.fromkeys(_span(s) for s in seg.snippets if _span(s) not in asked))
    if not new:
        return
    idx, _ = nearest_fragments(search, [Y[a:b] for a, b in new], k, normalise=False)
    asked.update(zip(new, idx, strict=True))
