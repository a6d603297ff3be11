"""Scoring a segmentation of concatenated clips whose contents and extents are known.

When an input is built by concatenating whole takes, the true boundary between two takes
is where one file ends, but a take usually starts and ends with the actor standing still:
the rest frames ending one take and starting the next form a *standing pause* in which no
frame is defined by the motion, so a segmentation cannot be asked to find the file's cut
inside it. The rule:

* the content sequence must be right (one snippet per clip, each matched to a fragment of
  the clip's content);
* a predicted boundary is right if it lies in ``[b - e - slack, b + s + slack]``, ``b``
  the true boundary (first frame of the next clip), ``e`` the rest frames ending the
  previous clip and ``s`` those starting the next (0 when the take moves at once, so
  outside a pause the rule is ``|boundary - b| <= slack``).

Rest frames are read from the motion itself: the frames after a clip's first frame
(before its last) whose every joint stays within ``tolerance`` radians of that first
(last) pose, counted up to the first frame that leaves it. The distance per joint is the
norm of the difference of the joints' exponential maps (`app.motion.pose.content_features`
columns), which is the rotation angle between the two poses for the small differences
that matter here.

Tolerance measured on the 36 Bandai ``_001`` bow, bye and guide takes of the 12 styles
(`tests/motion/test_segmentation.py`): a standing actor drifts by about 0.005-0.03 rad
per frame and a move away from rest crosses 0.1 rad within 1-3 frames, so
`DEFAULT_REST_TOLERANCE` = 0.1 rad (about 6 degrees on the joint that moved most). At
0.1 the takes start with 0-18 rest frames (median 3) and end with 0-45 (median 9); at
0.05 with 0-16 and 0-22 (medians 1.5 and 5), at 0.2 with 0-29 and 0-55 (medians 6 and
15.5), where slow starts (a sad bow leaning forward over 40 frames) begin to count as rest.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from app.motion.errors import ShapeError

__all__ = [
    "DEFAULT_REST_TOLERANCE",
    "DEFAULT_SLACK",
    "BoundaryScore",
    "rest_frames",
    "boundary_windows",
    "score_segmentation",
]

#: Radians every joint may stay away from a clip's first (last) pose and still be at rest.
DEFAULT_REST_TOLERANCE = 0.1
#: Frames a boundary may lie outside the standing pause (or, without one, off the cut).
DEFAULT_SLACK = 3


def _check_clip(name: str, X) -> np.ndarray:
    arr = np.asarray(X, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[0] == 0 or arr.shape[1] == 0 or arr.shape[1] % 3:
        raise ShapeError(
            f"{name} must have shape (n_frames >= 1, 3 * n_joints), got {arr.shape}"
        )
    if not np.isfinite(arr).all():
        raise ShapeError(f"{name} has non-finite values")
    return arr


def _leading_rest(X: np.ndarray, tolerance: float) -> int:
    """Frames after ``X[0]`` whose every joint stays within ``tolerance`` of ``X[0]``."""
    J = X.shape[1] // 3
    dev = np.sqrt(((X[1:] - X[0]) ** 2).reshape(len(X) - 1, J, 3).sum(-1)).max(-1)
    moved = np.flatnonzero(dev > tolerance)
    return int(moved[0]) if moved.size else len(X) - 1


def rest_frames(X, tolerance: float = DEFAULT_REST_TOLERANCE) -> tuple[int, int]:
    """Rest frames ``(s, e)`` starting and ending one clip.

    Parameters
    ----------
    X : (F, 3J) array
        Joint exponential maps of the clip (radians).
    tolerance : float
        Largest per-joint distance (radians) from the first / last pose still at rest.

    Returns
    -------
    s, e : int
        Frames after the first frame, and before the last, that stay at rest (0 when the
        clip moves at once; at most ``F - 1`` each).
    """
    Xc = _check_clip("X", X)
    if not tolerance >= 0:
        raise ShapeError(f"tolerance must be >= 0, got {tolerance}")
    return _leading_rest(Xc, tolerance), _leading_rest(Xc[::-1], tolerance)


def boundary_windows(
    clips: Sequence,
    *,
    tolerance: float = DEFAULT_REST_TOLERANCE,
    slack: int = DEFAULT_SLACK,
) -> list[tuple[int, int]]:
    """Allowed ranges (inclusive) of each boundary of the concatenation of ``clips``.

    The ``k``-th range belongs to the true boundary between clips ``k`` and ``k + 1`` at
    ``b = len(clips[0]) + .. + len(clips[k])``: ``(b - e_k - slack, b + s_{k+1} + slack)``
    with ``e_k`` the rest frames ending clip ``k`` and ``s_{k+1}`` those starting clip
    ``k + 1`` (`rest_frames`).
    """
    if slack < 0:
        raise ShapeError(f"slack must be >= 0, got {slack}")
    rests = [rest_frames(_check_clip(f"clips[{i}]", X), tolerance) for i, X in enumerate(clips)]
    windows = []
    b = 0
    for k in range(len(rests) - 1):
        b += len(clips[k])
        windows.append((b - rests[k][1] - slack, b + rests[k + 1][0] + slack))
    return windows


@dataclass(frozen=True)
class BoundaryScore:
    """Outcome of `score_segmentation` for one input.

    Attributes
    ----------
    right_sequence : bool
        The predicted content sequence equals the true one.
    right_boundaries : bool
        ``right_sequence`` and every predicted boundary inside its window.
    misses : tuple of int
        Frames outside the window of each wrong boundary (0 for a right one); empty when
        the sequence is wrong.
    """

    right_sequence: bool
    right_boundaries: bool
    misses: tuple[int, ...]


def score_segmentation(
    predicted_contents: Sequence,
    predicted_boundaries: Sequence[int],
    true_contents: Sequence,
    windows: Sequence[tuple[int, int]],
) -> BoundaryScore:
    """Score one segmentation by the rule of the module notes.

    Parameters
    ----------
    predicted_contents : sequence
        Content of each snippet's matched fragment, in input order.
    predicted_boundaries : sequence of int
        Input frames where snippets 2..N start (`Segmentation.boundaries`).
    true_contents : sequence
        Content of each clip of the input, in order.
    windows : sequence of (lo, hi)
        `boundary_windows` of the clips.
    """
    if len(windows) != max(len(true_contents) - 1, 0):
        raise ShapeError(
            f"{len(true_contents)} clips need {max(len(true_contents) - 1, 0)} windows, "
            f"got {len(windows)}"
        )
    if len(predicted_boundaries) != max(len(predicted_contents) - 1, 0):
        raise ShapeError(
            f"{len(predicted_contents)} snippets have {max(len(predicted_contents) - 1, 0)} "
            f"boundaries, got {len(predicted_boundaries)}"
        )
    if [str(c) for c in predicted_contents] != [str(c) for c in true_contents]:
        return BoundaryScore(False, False, ())
    misses = tuple(
        int(max(lo - x, x - hi, 0))
        for x, (lo, hi) in zip(predicted_boundaries, windows, strict=True)
    )
    return BoundaryScore(True, not any(misses), misses)
