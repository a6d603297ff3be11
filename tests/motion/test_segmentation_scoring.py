"""The scoring rule for segmentations of concatenated clips (standing pauses, slack)."""

from __future__ import annotations

import numpy as np
import pytest

from app.motion.errors import ShapeError
from app.motion.segmentation_scoring import (
    DEFAULT_SLACK,
    boundary_windows,
    rest_frames,
    score_segmentation,
)


def clip(rest_start: int, moving: int, rest_end: int, *, joints: int = 4,
         step: float = 0.5, drift: float = 0.0) -> np.ndarray:
    """A clip holding its first pose for ``rest_start`` frames after frame 0, moving one
    joint by ``step`` rad per frame for ``moving`` frames, then holding for ``rest_end``
    frames; ``drift`` rad per frame of slow motion during the leading hold."""
    n = 1 + rest_start + moving + rest_end
    X = np.zeros((n, 3 * joints))
    angle = np.concatenate([
        drift * np.arange(1 + rest_start),
        drift * rest_start + step * np.arange(1, moving + 1),
        np.full(rest_end, drift * rest_start + step * moving),
    ])
    X[:, 4] = angle  # joint 1, second axis
    return X


def test_rest_frames_counts_frames_at_the_held_poses():
    assert rest_frames(clip(5, 10, 7)) == (5, 7)
    assert rest_frames(clip(0, 10, 0)) == (0, 0)


def test_slow_drift_stays_rest_until_the_tolerance():
    X = clip(20, 10, 0, drift=0.019)  # 0.1 rad passed at frame 6
    assert rest_frames(X, 0.1)[0] == 5
    assert rest_frames(X, 0.2)[0] == 10


def test_one_joint_leaving_is_enough():
    X = np.zeros((10, 6))
    X[4:, 3] = 0.3  # joint 1 moves at frame 4, joint 0 never
    assert rest_frames(X, 0.1) == (3, 5)


def test_a_clip_at_rest_throughout():
    assert rest_frames(np.zeros((6, 3))) == (5, 5)


def test_windows_span_the_pause_plus_slack():
    a = clip(2, 10, 6)  # 19 frames, ends with 6 rest frames
    b = clip(4, 8, 1)  # 14 frames, starts with 4
    c = clip(0, 5, 0)  # 6 frames, moves at once
    windows = boundary_windows([a, b, c])
    s = DEFAULT_SLACK
    assert windows == [(19 - 6 - s, 19 + 4 + s), (33 - 1 - s, 33 + 0 + s)]
    assert boundary_windows([a, b, c], slack=0) == [(13, 23), (32, 33)]
    assert boundary_windows([a]) == []


def test_without_a_pause_the_rule_is_the_slack_around_the_cut():
    a, b = clip(0, 10, 0), clip(0, 10, 0)
    (window,) = boundary_windows([a, b])
    assert window == (11 - DEFAULT_SLACK, 11 + DEFAULT_SLACK)


def test_score_right_wrong_and_misses():
    windows = [(10, 20), (40, 42)]
    ok = score_segmentation(["bow", "bye", "guide"], [10, 43], ["bow", "bye", "guide"], windows)
    assert ok.right_sequence and not ok.right_boundaries
    assert ok.misses == (0, 1)
    good = score_segmentation(["bow", "bye", "guide"], [20, 40], ["bow", "bye", "guide"],
                              windows)
    assert good.right_boundaries and good.misses == (0, 0)
    early = score_segmentation(["bow", "bye", "guide"], [6, 41], ["bow", "bye", "guide"],
                               windows)
    assert early.misses == (4, 0)
    wrong = score_segmentation(["bow", "bow", "guide"], [15, 41], ["bow", "bye", "guide"],
                               windows)
    assert not wrong.right_sequence and not wrong.right_boundaries and wrong.misses == ()
    split = score_segmentation(["bow", "bye", "bye", "guide"], [15, 30, 41],
                               ["bow", "bye", "guide"], windows)
    assert not split.right_sequence


def test_single_clip_input_is_right_when_its_content_is():
    assert score_segmentation(["bow"], [], ["bow"], []).right_boundaries


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: rest_frames(np.zeros((0, 3))), "shape"),
        (lambda: rest_frames(np.zeros((4, 4))), "shape"),
        (lambda: rest_frames(np.full((4, 3), np.nan)), "non-finite"),
        (lambda: rest_frames(np.zeros((4, 3)), -0.1), "tolerance"),
        (lambda: boundary_windows([np.zeros((4, 3))] * 2, slack=-1), "slack"),
        (lambda: score_segmentation(["a", "b"], [3], ["a", "b"], []), "windows"),
        (lambda: score_segmentation(["a", "b"], [], ["a", "b"], [(1, 2)]), "boundaries"),
    ],
)
def test_validation(call, match):
    with pytest.raises(ShapeError, match=match):
        call()
