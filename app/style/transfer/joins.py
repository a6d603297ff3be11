"""Joins between the synthesized pieces (sec. 7, step 5) and how smooth they came out.

Pieces are concatenated as pose arrays in the database's joint charts. Across each join
the remaining jump of the joint rotations and root height is spread over frames on each
side (raised-cosine falloff), and so are the root velocity columns. Each side takes a part
of the jump in proportion to its width times its piece's activity, so a still gesture
next to a walk keeps its style and the walk takes the jump. The spread is at least
``width`` frames, more when the jump is large compared to how fast the pieces move (rotations
and root height judged apart, their units differ), at most ``max_width`` and
``max_share`` of each piece. `join_speed_ratio` measures
the result: the largest joint speed within a join's window over the largest elsewhere.
"""

from __future__ import annotations

import numpy as np

from app.motion import pose as pose_mod
from app.motion.charts import from_chart
from app.motion.kinematics import forward_kinematics
from app.motion.skeleton import Motion

__all__ = [
    "DEFAULT_MAX_SHARE",
    "join_pieces",
    "join_speed_ratio",
    "joint_speeds",
    "smooth_joins",
]

#: Most of a piece one side of a join may spread over.
DEFAULT_MAX_SHARE = 0.5


def _activity(Q: np.ndarray) -> float:
    """Mean squared frame-to-frame step of one piece's joint rotations (rad^2 / frame^2)."""
    return float(np.mean(np.sum(np.diff(Q, axis=0) ** 2, axis=1))) if len(Q) > 1 else 0.0


def _left_share(wl: int, wr: int, activity_l: float, activity_r: float) -> float:
    """Part of a join's jump the left piece takes: in proportion to width times activity.

    Spreading a share ``f`` of the jump over ``w`` frames adds about ``(f jump / w)^2``
    per frame to a piece's motion; relative to the piece's own activity that is smallest
    on both sides when ``f`` follows ``w * activity``. A still gesture next to a walk then
    keeps its own motion and the walk, which hardly notices, takes the jump. Measured on
    the 60 s bench input with per-snippet targets (foot clean-up off): the rating of the
    bye and guide slices moved 0.8-1.2 from their standalone blends with an even split,
    0.01-0.19 with this one.
    """
    a, b = wl * activity_l, wr * activity_r
    if a + b <= 0:
        return wl / (wl + wr)
    return a / (a + b)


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


def smooth_joins(
    P: np.ndarray,
    starts: np.ndarray,
    width: int,
    max_width: int,
    J: int,
    *,
    max_share: float = DEFAULT_MAX_SHARE,
) -> tuple[np.ndarray, list[tuple[int, int]]]:
    """Spread the jump at each join over both sides; returns the array and, per join, the
    frames spread on its left and right side.

    ``starts`` are the first frames of the pieces plus the total length. Each side gets
    at least ``width`` frames, more when the jump is large compared to the motion around
    it, at most ``max_width`` and ``max_share`` of its piece's frames. The jump is shared
    between the sides in proportion to width times activity (`_left_share`).
    """
    P = P.copy()
    F = P.shape[0]
    cols = np.r_[0 : 3 * J + 1]  # joint rotations and root height
    vel = np.r_[3 * J + 1 : 3 * J + 4]  # root dx, dz, dyaw
    widths: list[tuple[int, int]] = []
    for n in range(1, len(starts) - 1):
        j = int(starts[n])
        left_len = j - int(starts[n - 1])
        right_len = int(starts[n + 1]) - j
        caps = [
            max(0, min(max_width, length // 2, int(max_share * length)))
            for length in (left_len, right_len)
        ]
        if width == 0 or max(caps) == 0 or j <= 0 or j >= F:
            widths.append((0, 0))
            continue
        hi = max(max_width, width)
        need = max(_join_width(P, j, width, hi, c) for c in (cols[:-1], cols[-1:]))
        wl, wr = (min(cap, max(need, min(width, cap))) for cap in caps)
        widths.append((wl, wr))
        el = _activity(P[int(starts[n - 1]) : j, cols[:-1]])
        er = _activity(P[j : int(starts[n + 1]), cols[:-1]])
        fl = _left_share(wl, wr, el, er)
        # remove the jump (beyond the local slope) from both sides, shared as above
        for c, use_slope in ((cols, True), (vel, False)):
            left = P[j - 1, c]
            right = P[j, c]
            if use_slope and left_len > 1 and right_len > 1:
                left = left + 0.5 * (P[j - 1, c] - P[j - 2, c])
                right = right - 0.5 * (P[j + 1, c] - P[j, c])
            jump = right - left
            if wl:
                P[j - wl : j, c] += fl * _falloff(wl)[::-1, None] * jump
            if wr:
                P[j : j + wr, c] -= (1.0 - fl) * _falloff(wr)[:, None] * jump
    return P, widths


def joint_speeds(motion: Motion) -> np.ndarray:
    """Largest joint speed (F-1,) between consecutive frames, file units per frame."""
    p = forward_kinematics(motion)
    return np.linalg.norm(np.diff(p, axis=0), axis=-1).max(axis=1)


def join_speed_ratio(speeds: np.ndarray, joins: list[int], widths: list) -> float:
    """Largest speed within a join's blend window / largest speed elsewhere (``widths``
    per join: one width for both sides or ``(left, right)``)."""
    n = speeds.size
    if n == 0 or not joins:
        return 0.0
    near = np.zeros(n, dtype=bool)
    for j, w in zip(joins, widths, strict=True):
        wl, wr = (w, w) if np.ndim(w) == 0 else w
        near[max(0, j - 1 - max(1, wl)) : min(n, j + max(1, wr))] = True
    inside = speeds[~near]
    at = speeds[near]
    if at.size == 0:
        return 0.0
    if inside.size == 0 or inside.max() <= 0:
        return float("inf") if at.max() > 0 else 0.0
    return float(at.max() / inside.max())

def join_pieces(
    pieces: list[np.ndarray],
    Y: Motion,
    charts: np.ndarray,
    join_frames: int,
    max_join_frames: int,
    join_share: float,
):
    """Step 5 of the transfer: the pieces concatenated with smooth joins and decoded once.

    ``pieces`` are pose arrays with their joint columns in the joint ``charts`` (J, 3, 3)
    of the database (`app.motion.charts`).

    Returns the output motion (on ``Y``'s skeleton, starting where ``Y`` starts), the
    output frame where each piece starts (N + 1, the last the output length), the join
    frames and the join widths of `smooth_joins`.
    """
    lengths = [len(p) for p in pieces]
    starts = np.concatenate([[0], np.cumsum(lengths)])
    P = np.concatenate(pieces, axis=0)  # joint columns relative to the charts: small
    joins = [int(x) for x in starts[1:-1]]
    P, widths = smooth_joins(
        P, starts, join_frames, max_join_frames, Y.n_joints, max_share=join_share
    )
    # the first frame's root velocity is unused by decode; keep the start where Y starts
    out = pose_mod.decode(from_chart(P, charts), Y)
    return out, starts, joins, widths
