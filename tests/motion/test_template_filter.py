"""The template prefilter of the segmentation against large databases."""

from __future__ import annotations

import numpy as np
import pytest

from app.motion.dtw_neighbours import prepare_neighbours, ssd_neighbours
from app.motion.errors import ShapeError
from app.motion.resampling import summaries
from app.motion.segmentation import segment
from app.motion.template_filter import (
    SUMMARY_FRAMES,
    build_index,
    segment_prefiltered,
    window_candidates,
)


def _curve(rng, T: int, D: int = 6) -> np.ndarray:
    t = np.linspace(0.0, 1.0, T)[:, None]
    f = rng.uniform(0.5, 2.5, size=(1, D))
    ph = rng.uniform(0, 2 * np.pi, size=(1, D))
    return np.sin(2 * np.pi * f * t + ph) * rng.uniform(0.5, 2.0, size=(1, D))


def _warped(X: np.ndarray, factor: float) -> np.ndarray:
    T = X.shape[0]
    u = np.linspace(0.0, T - 1, max(2, int(round(T * factor))))
    return np.stack([np.interp(u, np.arange(T), X[:, d]) for d in range(X.shape[1])], axis=1)


@pytest.fixture(scope="module")
def database():
    rng = np.random.default_rng(7)
    return [_curve(rng, int(rng.integers(40, 80))) for _ in range(300)]


def test_summaries_resample_each_sequence_to_the_same_frames():
    ramp = np.linspace(0.0, 1.0, 37)[:, None] * np.array([[1.0, -2.0]])
    S = summaries([ramp, ramp[::3]], SUMMARY_FRAMES)
    assert S.shape == (2, SUMMARY_FRAMES * 2)
    expected = np.linspace(0.0, 1.0, SUMMARY_FRAMES)[:, None] * np.array([[1.0, -2.0]])
    np.testing.assert_allclose(S[0], expected.ravel(), atol=1e-12)
    np.testing.assert_allclose(S[1], expected.ravel(), atol=1e-12)
    with pytest.raises(ShapeError, match="sequence 1"):
        summaries([ramp, np.zeros((3, 3))], SUMMARY_FRAMES)


def test_candidates_hold_the_fragments_an_input_is_made_of(database):
    rng = np.random.default_rng(1)
    used = rng.choice(len(database), size=6, replace=False)
    Y = np.concatenate([_warped(database[j], rng.uniform(0.8, 1.25)) for j in used])
    index = build_index(database)
    cand = window_candidates(Y, index, per_window=4)
    assert set(used.tolist()) <= set(cand.tolist())
    assert len(cand) < len(database) / 2  # a real reduction (windows x 4 at most)
    assert np.all(np.diff(cand) > 0) and cand[0] >= 0 and cand[-1] < len(database)


def test_segmenting_against_the_candidates_gives_the_full_result(database):
    rng = np.random.default_rng(2)
    used = rng.choice(len(database), size=8, replace=False)
    Y = np.concatenate([_warped(database[j], rng.uniform(0.8, 1.25)) for j in used])
    Y = Y + rng.normal(scale=0.02, size=Y.shape)
    full = segment(Y, database, max_ratio=3.0)
    cand = window_candidates(Y, build_index(database))
    pre = segment(Y, database, max_ratio=3.0, candidates=cand)
    assert [(s.input_start, s.input_end, s.fragment) for s in pre.snippets] == [
        (s.input_start, s.input_end, s.fragment) for s in full.snippets
    ]
    assert [s.fragment for s in full.snippets] == used.tolist()


def _key(seg):
    return [(s.input_start, s.input_end, s.fragment) for s in seg.snippets]


def _near_copies(seed: int):
    """40 curves with two warped, offset near-copies each; an input of 8 of the 120."""
    rng = np.random.default_rng(seed)
    bases = [_curve(rng, int(rng.integers(40, 80))) for _ in range(40)]
    db = [b if c == 0 else _warped(b, rng.uniform(0.9, 1.1)) + rng.normal(scale=0.05, size=(1, 6))
          for b in bases for c in range(3)]
    used = rng.choice(len(db), size=8, replace=False)
    Y = np.concatenate([_warped(db[j], rng.uniform(0.8, 1.25)) for j in used])
    return db, Y + rng.normal(scale=0.05, size=(1, 6))


@pytest.mark.parametrize("seed", [1, 3, 4])
def test_refining_through_the_neighbours_finds_the_near_copy_the_windows_missed(seed):
    db, Y = _near_copies(seed)
    index, near = build_index(db), ssd_neighbours(db, 4)[0]
    full = segment(Y, db, max_ratio=3.0)
    windows_only = segment_prefiltered(Y, db, index, near, per_window=1, rounds=0, max_ratio=3.0)
    assert _key(windows_only) != _key(full)  # one window candidate each misses a copy
    assert _key(windows_only) == _key(
        segment(Y, db, max_ratio=3.0, candidates=window_candidates(Y, index, per_window=1))
    )
    refined = segment_prefiltered(Y, db, index, near, per_window=1, max_ratio=3.0)
    assert _key(refined) == _key(full)
    assert refined.total_cost <= windows_only.total_cost
    assert len(refined.candidates) < len(db) / 2
    # without neighbours there is nothing to refine with
    assert _key(segment_prefiltered(Y, db, index, per_window=1, max_ratio=3.0)) == _key(
        windows_only
    )


@pytest.mark.parametrize("seed", [1, 3, 4])
def test_refining_by_the_snippets_least_ssd_fragments_finds_the_full_result(seed):
    db, Y = _near_copies(seed)
    index, search = build_index(db), prepare_neighbours(db)
    full = segment(Y, db, max_ratio=3.0)
    windows_only = segment_prefiltered(Y, db, index, per_window=1, max_ratio=3.0)
    assert _key(windows_only) != _key(full)
    refined = segment_prefiltered(Y, db, index, search=search, per_window=1, snippet_k=4,
                                  max_ratio=3.0)
    assert _key(refined) == _key(full)
    assert refined.total_cost <= windows_only.total_cost
    assert len(refined.candidates) < len(db) / 2


def test_segment_prefiltered_rejects_bad_arguments(database):
    index = build_index(database)
    Y = database[0]
    with pytest.raises(ShapeError, match="candidates"):
        segment_prefiltered(Y, database, index, candidates=[0])
    with pytest.raises(ShapeError, match="rounds"):
        segment_prefiltered(Y, database, index, rounds=-1)
    with pytest.raises(ShapeError, match="snippet_k"):
        segment_prefiltered(Y, database, index, snippet_k=0)
    with pytest.raises(ShapeError, match="search holds 5"):
        segment_prefiltered(Y, database, index, search=prepare_neighbours(database[:5]))
    for bad in (np.zeros((3, 2), dtype=np.int64), np.full((len(database), 2), len(database)),
                np.zeros((len(database), 2))):
        with pytest.raises(ShapeError, match="neighbours"):
            segment_prefiltered(Y, database, index, bad)


def test_small_databases_and_bad_arguments(database):
    index = build_index(database[:5])
    Y = database[0]
    np.testing.assert_array_equal(window_candidates(Y, index, per_window=5), np.arange(5))
    with pytest.raises(ShapeError, match="per_window"):
        window_candidates(Y, index, per_window=0)
    with pytest.raises(ShapeError, match="shape"):
        window_candidates(Y[:, :3], index)
    short = window_candidates(Y[:3], build_index(database), per_window=2)  # shorter than a window
    assert 1 <= len(short) <= 2 * 3


@pytest.mark.realdata
def test_the_transfer_segments_large_databases_through_the_prefilter(bandai_dir, monkeypatch):
    """`segment_input` uses the prefilter from PREFILTER_MIN_FRAGMENTS fragments on, and
    on a real take gives the same snippets as against every fragment."""
    from app.motion import bvh
    from app.style.transfer import segmenting
    from app.style.transfer.database import build_database

    takes = [
        bvh.parse((bandai_dir / f"dataset-1_{c}_{s}_001.bvh").read_text())
        for c in ("walk", "bow", "bye") for s in ("normal", "happy", "sad", "angry")
    ]  # fmt: skip
    motions = [m.slice(a, a + 60) for m in takes for a in (0, 40)]
    n = len(motions)
    db = build_database(motions, np.zeros((n, 3)), np.zeros((n, 3)), ids=list(range(n)))
    Y = bvh.parse((bandai_dir / "dataset-1_bow_proud_001.bvh").read_text())
    seen = []
    real = segmenting.segment_prefiltered
    monkeypatch.setattr(
        segmenting, "segment_prefiltered", lambda *a, **k: seen.append(1) or real(*a, **k)
    )
    full = segmenting.segment_input(Y, db, prefilter=False).seg
    assert not seen
    monkeypatch.setattr(segmenting, "PREFILTER_MIN_FRAGMENTS", n)
    pre = segmenting.segment_input(Y, db).seg
    assert seen and len(pre.candidates) < n
    assert [(s.input_start, s.input_end, s.fragment) for s in pre.snippets] == [
        (s.input_start, s.input_end, s.fragment) for s in full.snippets
    ]
