"""Joins between the synthesized pieces (sec. 7, step 5) and how smooth they came out.

Pieces are concatenated as pose arrays in the database's joint charts. Across each join
the remaining jump of the joint rotations and root height is spread over frames on each
side (half of the jump removed from each side, raised-cosine falloff), and so are the root
velocity columns. The spread is at least ``width`` frames, more when the jump is large
compared to how fast the pieces move (so the blended frames move no faster than the motion
around them), at most ``max_width`` and half of each piece. `join_speed_ratio` measures
the result: the largest joint speed within a join's window over the largest elsewhere.
"""

from __future__ import annotations

import numpy as np

from app.motion.kinematics import forward_kinematics
from app.motion.skeleton import Motion

__all__ = ["join_speed_ratio", "joint_speeds", "smooth_joins"]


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


def joint_speeds(motion: Motion) -> np.ndarray:
    """Largest joint speed (F-1,) between consecutive frames, file units per frame."""
    p = forward_kinematics(motion)
    return np.linalg.norm(np.diff(p, axis=0), axis=-1).max(axis=1)


def join_speed_ratio(speeds: np.ndarray, joins: list[int], widths: list[int]) -> float:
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
