"""Joins and feet of the transfer pipeline on synthetic pose arrays (no corpus needed)."""

from __future__ import annotations

import numpy as np
import pytest

from app.motion.errors import ShapeError
from app.style.transfer.feet import real_contacts
from app.style.transfer.joins import join_speed_ratio, smooth_joins
from app.style.transfer.targets import snippet_targets

J = 2  # two joints: D = 3 J + 4 = 10 columns


def _pieces(active_amplitude: float, still_offset: float, n: int = 120) -> np.ndarray:
    """An active piece (a sine on every joint column) then a still one at an offset."""
    t = np.arange(n)
    active = np.zeros((n, 3 * J + 4))
    active[:, : 3 * J] = active_amplitude * np.sin(2 * np.pi * t / 30)[:, None]
    still = np.zeros((n, 3 * J + 4))
    still[:, : 3 * J] = still_offset
    return np.concatenate([active, still])


def test_a_still_piece_keeps_its_motion_and_the_active_one_takes_the_jump():
    P = _pieces(0.3, 1.0)
    starts = np.array([0, 120, 240])
    out, widths = smooth_joins(P, starts, 20, 40, J)
    (wl, wr) = widths[0]
    assert wl > 0 and wr > 0
    change = np.abs(out - P)[:, : 3 * J].sum(axis=1)
    # nearly all of the correction is on the active side
    assert change[120:].sum() < 0.02 * change[:120].sum()
    # the still piece barely moves: its frame-to-frame steps stay tiny
    steps = np.abs(np.diff(out[120:, : 3 * J], axis=0)).max()
    assert steps < 1e-3
    # the jump itself is gone
    assert np.abs(out[120, : 3 * J] - out[119, : 3 * J]).max() < 0.05


def test_equal_pieces_share_the_jump_evenly():
    P = _pieces(0.3, 0.0)
    P[120:, : 3 * J] = P[:120, : 3 * J] + 1.0  # the same motion, offset
    out, widths = smooth_joins(P, np.array([0, 120, 240]), 10, 20, J)
    wl, wr = widths[0]
    assert wl == wr
    left = (out - P)[120 - wl : 120, 0].max()
    right = (P - out)[120 : 120 + wr, 0].max()
    assert left == pytest.approx(right, rel=0.1)


def test_join_width_is_capped_by_the_share_of_a_piece():
    P = _pieces(0.3, 1.0, n=40)
    _, widths = smooth_joins(P, np.array([0, 40, 80]), 30, 60, J, max_share=0.25)
    assert max(widths[0]) <= 10
    speeds = np.ones(79)
    assert join_speed_ratio(speeds, [40], widths) == pytest.approx(1.0)


def test_only_real_contacts_are_pinned():
    F = 60
    pos = np.zeros((F, 1, 3))
    pos[:, 0, 0] = np.concatenate([np.zeros(30), np.linspace(0, 3, 30)])  # slides late
    flags = np.zeros((F, 1), dtype=bool)
    flags[2:5] = True  # too short
    flags[10:28] = True  # planted, no slide
    flags[35:58] = True  # slides 2.3 units
    kept = real_contacts(flags, pos, [0], min_frames=6, min_slide=1.0)
    assert not kept[2:5].any() and not kept[10:28].any() and kept[35:58].all()
    assert (kept != flags).sum() == 3 + 18


def test_snippet_targets_from_a_constant_or_a_trajectory():
    ranges = [(0, 2), (2, 5)]
    np.testing.assert_allclose(snippet_targets((1, 2, 3), ranges, 5), [[1, 2, 3]] * 2)
    traj = np.array([[0, 0, 0], [2, 2, 2], [1, 1, 1], [1, 1, 1], [4, 4, 4]], float)
    np.testing.assert_allclose(snippet_targets(traj, ranges, 5), [[1, 1, 1], [2, 2, 2]])
    with pytest.raises(ShapeError, match=r"\(5, 3\)"):
        snippet_targets(traj[:4], ranges, 5)
    with pytest.raises(ShapeError, match="3 finite"):
        snippet_targets((1.0, np.nan, 0.0), ranges, 5)
