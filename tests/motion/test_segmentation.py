"""Connected-word segmentation (eq. 8-11): exactness, recovery, options, validation."""

from __future__ import annotations

import itertools
import tracemalloc

import numpy as np
import pytest

from app.motion.errors import MotionError, ShapeError
from app.motion.segmentation import Segmentation, segment
from app.style.transfer.segmenting import DEFAULT_MAX_RATIO as TRANSFER_MAX_RATIO


def dtw_cost(A: np.ndarray, B: np.ndarray) -> float:
    """Plain O(n m) DTW with the three steps of eq. 10 (reference implementation)."""
    n, m = len(A), len(B)
    d = ((A[:, None, :] - B[None, :, :]) ** 2).sum(-1)
    acc = np.full((n, m), np.inf)
    for i in range(n):
        for j in range(m):
            if i == 0 and j == 0:
                acc[i, j] = d[0, 0]
                continue
            best = np.inf
            if i > 0:
                best = min(best, acc[i - 1, j])
            if j > 0:
                best = min(best, acc[i, j - 1])
            if i > 0 and j > 0:
                best = min(best, acc[i - 1, j - 1])
            acc[i, j] = best + d[i, j]
    return float(acc[-1, -1])


def compositions(T: int, max_parts: int):
    for k in range(1, min(T, max_parts) + 1):
        for cuts in itertools.combinations(range(1, T), k - 1):
            bounds = (0, *cuts, T)
            yield [(bounds[i], bounds[i + 1]) for i in range(k)]


def brute_force(Y, frags, *, max_parts, penalty=0.0, min_ratio=None, max_ratio=None):
    best = np.inf
    for parts in compositions(len(Y), max_parts):
        total = penalty * (len(parts) - 1)
        for a, b in parts:
            costs = []
            for X in frags:
                n = len(X)
                lo = 1 if min_ratio is None else max(1, int(np.ceil(min_ratio * n - 1e-9)))
                hi = len(Y) if max_ratio is None else max(1, int(np.floor(max_ratio * n + 1e-9)))
                if lo <= b - a <= hi:
                    costs.append(dtw_cost(Y[a:b], X))
            if not costs:
                total = np.inf
                break
            total += min(costs)
        best = min(best, total)
    return best


def check_consistent(seg: Segmentation, Y, frags, penalty=0.0):
    assert seg.snippets[0].input_start == 0
    assert seg.snippets[-1].input_end == len(Y)
    for a, b in zip(seg.snippets, seg.snippets[1:], strict=False):
        assert a.input_end == b.input_start
    recomputed = 0.0
    for s in seg.snippets:
        c = dtw_cost(Y[s.input_start : s.input_end], frags[s.fragment])
        assert s.cost == pytest.approx(c, rel=1e-7, abs=1e-7)
        recomputed += c
    recomputed += penalty * (len(seg.snippets) - 1)
    assert seg.total_cost == pytest.approx(recomputed, rel=1e-7, abs=1e-7)


@pytest.mark.parametrize("seed", range(25))
def test_exact_against_brute_force_without_bounds(seed):
    rng = np.random.default_rng(seed)
    T = int(rng.integers(1, 8))
    D = int(rng.integers(1, 4))
    frags = [rng.normal(size=(int(rng.integers(1, 5)), D)) for _ in range(int(rng.integers(1, 4)))]
    Y = rng.normal(size=(T, D))
    penalty = float(rng.choice([0.0, 0.5, 3.0]))
    seg = segment(Y, frags, min_ratio=None, max_ratio=None, transition_penalty=penalty)
    check_consistent(seg, Y, frags, penalty)
    expected = brute_force(Y, frags, max_parts=T, penalty=penalty)
    assert seg.total_cost == pytest.approx(expected, rel=1e-9, abs=1e-9)


@pytest.mark.parametrize("seed", range(15))
def test_one_to_three_fragments_brute_force(seed):
    """Inputs built from 1-3 fragments: the optimum over <= 3 snippets is never beaten."""
    rng = np.random.default_rng(100 + seed)
    D = 2
    frags = [rng.normal(size=(int(rng.integers(2, 4)), D)) for _ in range(3)]
    order = rng.integers(0, 3, size=int(rng.integers(1, 4)))
    Y = np.concatenate([frags[k] for k in order]) + 0.05 * rng.normal(size=(1, D))
    Y = Y[:9]
    seg = segment(Y, frags, min_ratio=None, max_ratio=None)
    check_consistent(seg, Y, frags)
    assert seg.total_cost <= brute_force(Y, frags, max_parts=3) + 1e-9
    assert seg.total_cost == pytest.approx(brute_force(Y, frags, max_parts=len(Y)), abs=1e-9)


@pytest.mark.parametrize("seed", range(15))
def test_length_bounds_are_respected(seed):
    rng = np.random.default_rng(200 + seed)
    frags = [rng.normal(size=(int(rng.integers(2, 5)), 2)) for _ in range(3)]
    Y = rng.normal(size=(int(rng.integers(3, 9)), 2))
    try:
        seg = segment(Y, frags, min_ratio=0.5, max_ratio=2.0)
    except MotionError:
        assert brute_force(Y, frags, max_parts=len(Y), min_ratio=0.5, max_ratio=2.0) == np.inf
        return
    check_consistent(seg, Y, frags)
    for s in seg.snippets:
        n = len(frags[s.fragment])
        assert np.ceil(0.5 * n) <= s.n_frames <= 2 * n
    # a heuristic under bounds, but never better than the true constrained optimum
    lower = brute_force(Y, frags, max_parts=len(Y), min_ratio=0.5, max_ratio=2.0)
    assert seg.total_cost >= lower - 1e-9


def smooth_fragment(rng, n, D):
    t = np.linspace(0, 1, n)[:, None]
    freq = rng.uniform(0.5, 2.0, size=(1, D))
    phase = rng.uniform(0, 2 * np.pi, size=(1, D))
    return 3.0 * np.sin(2 * np.pi * freq * t + phase) + rng.normal(size=(1, D))


def warp(X, factor):
    n = max(2, int(round(len(X) * factor)))
    src = np.linspace(0, len(X) - 1, n)
    return np.stack([np.interp(src, np.arange(len(X)), X[:, d]) for d in range(X.shape[1])], 1)


def test_recovers_time_warped_concatenation():
    rng = np.random.default_rng(7)
    D = 12
    frags = [smooth_fragment(rng, int(rng.integers(40, 80)), D) for _ in range(10)]
    order = [3, 1, 4, 1, 5, 9, 2, 6]
    pieces, bounds = [], [0]
    for k in order:
        piece = warp(frags[k], rng.choice([0.7, 0.8, 1.25, 1.3]))
        pieces.append(piece + 0.05 * rng.normal(size=piece.shape))
        bounds.append(bounds[-1] + len(piece))
    Y = np.concatenate(pieces)
    seg = segment(Y, frags)
    assert seg.fragments == order
    for s, a, b in zip(seg.snippets, bounds[:-1], bounds[1:], strict=True):
        assert abs(s.input_start - a) <= 2
        assert abs(s.input_end - b) <= 2


def test_candidates_restrict_and_keep_original_indices():
    rng = np.random.default_rng(3)
    frags = [smooth_fragment(rng, 30, 4) for _ in range(6)]
    Y = np.concatenate([frags[4], frags[2]])
    seg = segment(Y, frags, candidates=[4, 2])
    assert seg.fragments == [4, 2]
    assert seg.candidates == (2, 4)
    seg_other = segment(Y, frags, candidates=[0, 1])
    assert set(seg_other.fragments) <= {0, 1}
    assert seg_other.total_cost > seg.total_cost


def test_penalty_reduces_number_of_snippets():
    rng = np.random.default_rng(5)
    frags = [rng.normal(size=(3, 2)) for _ in range(4)]
    Y = rng.normal(size=(40, 2))
    few = segment(Y, frags, min_ratio=None, max_ratio=None, transition_penalty=100.0)
    many = segment(Y, frags, min_ratio=None, max_ratio=None)
    assert len(few.snippets) < len(many.snippets)
    assert few.match_cost >= many.match_cost


def test_block_size_does_not_change_result():
    rng = np.random.default_rng(11)
    frags = [smooth_fragment(rng, int(rng.integers(10, 20)), 3) for _ in range(5)]
    Y = np.concatenate([warp(frags[k], 1.1) for k in (0, 3, 2)])
    ref = segment(Y, frags, block_rows=1)
    for rows in (2, 7, 1000, None):
        other = segment(Y, frags, block_rows=rows)
        assert [(s.input_start, s.input_end, s.fragment) for s in other.snippets] == [
            (s.input_start, s.input_end, s.fragment) for s in ref.snippets
        ]
        assert other.total_cost == pytest.approx(ref.total_cost, rel=1e-9)
    single = segment(Y, frags, precision="float32")
    assert [(s.input_start, s.input_end, s.fragment) for s in single.snippets] == [
        (s.input_start, s.input_end, s.fragment) for s in ref.snippets
    ]
    assert single.total_cost == pytest.approx(ref.total_cost, rel=1e-4)


def test_working_memory_is_linear():
    """Peak traced memory grows with T + ΣT_j, not with T * ΣT_j."""
    rng = np.random.default_rng(0)
    D = 8

    def peak(T, n_frag):
        frags = [rng.normal(size=(50, D)) for _ in range(n_frag)]
        Y = rng.normal(size=(T, D))
        segment(Y, frags, block_rows=16)  # warm-up (compilation)
        tracemalloc.start()
        segment(Y, frags, block_rows=16)
        _, top = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        return top

    small = peak(400, 8)
    big = peak(1600, 32)  # T and ΣT_j both x4: a quadratic table would be x16
    assert big < 6 * small
    assert big < 1600 * 32 * 50 * 8 / 4  # far below one T x ΣT_j float table


@pytest.mark.parametrize(
    ("Y", "frags", "kwargs", "match"),
    [
        (np.zeros(5), [np.zeros((2, 1))], {}, "shape"),
        (np.zeros((0, 2)), [np.zeros((2, 2))], {}, "at least one frame"),
        (np.zeros((5, 2)), [], {}, "at least one fragment"),
        (np.zeros((5, 2)), [np.zeros((2, 3))], {}, "width 3"),
        (np.zeros((5, 2)), [np.zeros((0, 2))], {}, "empty"),
        (np.full((5, 2), np.nan), [np.zeros((2, 2))], {}, "non-finite"),
        (np.zeros((5, 2)), [np.zeros((2, 2))], {"transition_penalty": -1.0}, "penalty"),
        (np.zeros((5, 2)), [np.zeros((2, 2))], {"min_ratio": 3.0, "max_ratio": 2.0}, "exceeds"),
        (np.zeros((5, 2)), [np.zeros((2, 2))], {"candidates": [3]}, "candidates"),
        (np.zeros((5, 2)), [np.zeros((2, 2))], {"block_rows": 0}, "block_rows"),
        (np.zeros((5, 2)), [np.zeros((2, 2))], {"blas_threads": 0}, "blas_threads"),
        (np.zeros((5, 2)), [np.zeros((2, 2))], {"precision": "half"}, "precision"),
    ],
)
def test_validation(Y, frags, kwargs, match):
    with pytest.raises(ShapeError, match=match):
        segment(Y, frags, **kwargs)


def test_infeasible_bounds_raise():
    with pytest.raises(MotionError, match="length bounds"):
        segment(np.zeros((3, 1)), [np.zeros((10, 1))], min_ratio=0.9, max_ratio=1.1)


BANDAI_STYLES = (
    "normal", "happy", "sad", "angry", "proud", "not-confident",
    "masculinity", "feminine", "childish", "old", "tired", "active",
)


@pytest.fixture(scope="module")
def bandai_features(bandai_dir):
    """Pose arrays and charted content features (the features the transfer matches)."""
    from app.motion import bvh, pose
    from app.motion.charts import joint_charts, to_chart

    poses = {}
    for style in BANDAI_STYLES:
        for content in ("bow", "bye", "guide"):
            text = (bandai_dir / f"dataset-1_{content}_{style}_001.bvh").read_text()
            poses[content, style] = pose.encode(bvh.parse(text))
    charts = joint_charts(list(poses.values()))
    return poses, lambda P: pose.content_features(to_chart(P, charts))


def _held_out_recovery(poses, features, *, learned_metric: bool) -> tuple[int, int]:
    """(right content sequences, right sequences with every boundary right by
    `app.motion.segmentation_scoring`) over the 12 held-out styles x 2 orders."""
    from app.motion.content_metric import learn_content_metric
    from app.motion.segmentation_scoring import boundary_windows, score_segmentation

    orders = (("bow", "bye", "guide"), ("guide", "bow", "bye", "bow"))
    right_sequence = right_boundaries = 0
    for held_out in BANDAI_STYLES:
        keys = [k for k in poses if k[1] != held_out]
        db = [features(poses[k]) for k in keys]
        T = np.eye(db[0].shape[1])
        if learned_metric:  # from the database's own content labels only
            T = learn_content_metric(db, [k[0] for k in keys])
        db = [np.ascontiguousarray(X @ T) for X in db]
        for order in orders:
            pieces = [poses[c, held_out] for c in order]
            clips = [features(p) for p in pieces]
            Y = np.ascontiguousarray(np.concatenate(clips) @ T)
            seg = segment(Y, db, max_ratio=TRANSFER_MAX_RATIO)
            score = score_segmentation(
                [keys[s.fragment][0] for s in seg.snippets], seg.boundaries, order,
                boundary_windows(clips),
            )
            right_sequence += score.right_sequence
            right_boundaries += score.right_boundaries
    return right_sequence, right_boundaries


@pytest.mark.realdata
@pytest.mark.parametrize(("learned_metric", "sequences", "boundaries"),
                         [(False, 13, 9), (True, 19, 13)])
def test_recovers_bandai_clips_of_a_held_out_style(
    bandai_features, learned_metric, sequences, boundaries
):
    """Whole bow, bye, guide clips of one style against the 11 other styles' clips.

    All 12 held-out styles in two orders (bow-bye-guide and guide-bow-bye-bow), 24
    inputs, with the transfer's length bounds (snippets up to 3 times their fragment: a
    style changes a clip's duration by up to about 3 times). Scored by
    `app.motion.segmentation_scoring`: the content sequence must be right, and each
    boundary must lie in the standing pause between two clips (the rest frames ending one
    and starting the next, every joint within 0.1 rad of the clip's last / first pose)
    or within 3 frames of it. Measured with the plain charted features: 13 of 24 right
    content sequences, 9 of 24 also every boundary right. With the content metric
    learned from the database's labels (`app.motion.content_metric`, what the transfer
    uses when fragments have action names): 19 and 13. (Under the earlier rule, every
    boundary within 2 frames of the file cut: 13 / 5 and 19 / 8.)

    The misses with the learned metric (5 sequences): the normal bow (both upper arms
    raised about 1.9 rad before a small bend) is taken for a bye and the normal guide for
    a bow, and the not-confident bye (arms held low in front) is swallowed by a bow, in
    both orders; the feminine guide of bow-bye-guide becomes a second bye. The first
    three are recognition failures of the clip itself: each clip alone, aligned (eq. 3)
    with every database fragment within the length bounds, is nearest a fragment of
    another content (3 of the 36 clips; with plain features 4: the normal bye, the
    not-confident bye, the feminine bow and guide), so no segmentation option can fix
    those 4 inputs. Wrong boundaries of right sequences (6): happy (both orders, 8-12
    frames after the pause), angry bow-bye-guide (3 after), tired and active
    guide-bow-bye-bow (the guide fragment's final hold stretched 30 and 9 frames into
    the bow), feminine guide-bow-bye-bow (13-126 frames off).

    Measured under the rule and not adopted (right sequences / boundaries of 24, learned
    metric unless said; frame costs average 24 under the metric, 2.7 plain):

    * minimum snippet length 0.7, 0.8, 0.9 times the fragment with a transition penalty
      of 0, 3, 10 or 30 mean frame costs: at best 17 / 10; minimum 0.5 with penalty 3,
      10, 30: 18 / 12, 14 / 11, 7 / 4 (plain: 13 / 9 at 3, then down to 8 / 2);
      minimum 0.3 or 0.4: unchanged; maximum 2, 2.5, 4 times: 17 / 9, 18 / 12, 18 / 13;
    * segmentation over content classes (neighbouring snippets of one content merged):
      19 / 13 (plain 14 / 9); rescoring each snippet to the content of its nearest
      fragment over that snippet: 19 / 13 (plain 14 / 9; with merging 15 / 9); to the
      content with the lowest mean over its 3 or 11 nearest fragments: 18 / 13 and
      20 / 13, but plain 12 / 7 and 8 / 5;
    * velocities (per-frame gradient of the features) appended: 16 / 9 (plain, weight 1,
      3, 10: 13 / 9, 13 / 7, 9 / 5), and metric learning 5 times slower;
    * metric variants: shrinkage ``r`` 0.1, 0.3, 3, 10: 17 / 8, 17 / 9, 17 / 11,
      16 / 10; towards ``(tr W / D) I`` (r 1, 3): 17 / 12, 17 / 11; ``mu ** 0.75``
      instead of ``sqrt(mu)``: 19 / 12; whitening alone: 7 / 4; plain features mixed in
      (30 % of the energy): 16 / 9; scatter from all pairs, or without rest frames:
      the same 3 clip errors, 18-19 / 12-13; per-content averaged templates (DTW
      barycentres) instead of fragments: 3-4 clip errors;
    * features relative to the rest pose (each fragment minus its first frame, the input
      minus its first): plain 15 / 6, learned 13 / 4;
    * moving each boundary to the quietest input frame (lowest feature speed) within 10,
      20 or 30 frames: 19 / 12, 19 / 14, 19 / 14 (plain 8-10): too small and too
      dependent on the radius to adopt.

    Earlier, under the 2-frame rule (plain features, of 24): trimming the rest frames of
    both the input clips and the fragments (at 5-20 % of each clip's largest deviation
    from its first and last pose) 8-13 / 2-5; the features of
    `app.motion.clustering.matching_features` (per fragment mean removed and divided by
    its RMS; the input standardised as a whole, or its mean over a sliding window
    removed) 3-10 / 0-1; moving the input's mean posture onto the database's 16 / 4
    (only sound when the input mixes contents as the database does); a transition
    penalty of 1 or 10 changes nothing, 50 and 200 give 9 and 5 sequences; bounds of
    0.7-1.4 or 0.6-1.7 times 9 / 0-2.
    """
    poses, features = bandai_features
    got = _held_out_recovery(poses, features, learned_metric=learned_metric)
    assert got[0] >= sequences
    assert got[1] >= boundaries
