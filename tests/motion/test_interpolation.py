"""Resampling and space-time interpolation (sec. 5): endpoints, symmetry, continuity,
extrapolation, rate columns, joint charts and blends of real takes."""

from __future__ import annotations

import doctest

import numpy as np
import pytest

from app.motion import bvh, dtw, pose, resampling, time_warp
from app.motion.charts import from_chart, joint_charts, to_chart
from app.motion.errors import MotionError, ShapeError, SkeletonMismatch
from app.motion.interpolation import blend_motions, space_time_interpolate
from app.motion.kinematics import forward_kinematics
from app.motion.quality import frame_jerk, jerk
from app.motion.resampling import flat_pose_vector, resample, sample_frames
from app.motion.rotations import expmap_to_matrix
from app.motion.time_warp import path_timings, space_time_warp, warp_curve

ALPHAS = np.round(np.arange(-0.25, 1.2501, 0.125), 3)


def smooth_pair(seed: int = 0, Ti: int = 60, Tj: int = 85, D: int = 6):
    """Two smooth fragments with the same 'content' and different timing."""
    rng = np.random.default_rng(seed)
    freqs = rng.uniform(1, 4, size=D)
    phase = rng.uniform(0, np.pi, size=D)

    def make(T, warp):
        t = warp(np.linspace(0, 1, T))[:, None]
        return np.sin(2 * np.pi * freqs * t + phase) + 0.05 * rng.normal(size=(T, D))

    return make(Ti, lambda t: t), make(Tj, lambda t: t**1.4)


# --------------------------------------------------------------------------- resampling


def test_resample_keeps_endpoints_and_is_exact_on_linear_signals():
    t = np.arange(37.0)
    X = np.stack([2 * t + 1, -0.5 * t], axis=1)
    for n in (2, 10, 37, 100):
        Y = resample(X, n)
        assert Y.shape == (n, 2)
        np.testing.assert_allclose(Y[[0, -1]], X[[0, -1]])
        s = np.linspace(0, 36, n)
        np.testing.assert_allclose(Y, np.stack([2 * s + 1, -0.5 * s], axis=1), atol=1e-12)
    np.testing.assert_allclose(resample(X, 37), X)
    assert resample(X, 1).tolist() == [X[0].tolist()]
    assert resample(X[:1], 4).tolist() == [X[0].tolist()] * 4


def test_resample_samples_between_frames_not_nearest():
    X = np.array([[0.0], [1.0]])
    np.testing.assert_allclose(resample(X, 5).ravel(), [0, 0.25, 0.5, 0.75, 1.0])


def test_resample_rate_columns_keep_the_total():
    rng = np.random.default_rng(1)
    X = rng.normal(size=(50, 3))
    for n in (7, 50, 133):
        Y = resample(X, n, rate_columns=[2])
        assert Y[1:, 2].sum() == pytest.approx(X[1:, 2].sum())
        np.testing.assert_allclose(Y[:, :2], resample(X[:, :2], n))
    same = resample(X, 50, rate_columns=slice(1, 3))
    np.testing.assert_allclose(same[1:], X[1:])  # row 0 of a rate column copies row 1
    np.testing.assert_allclose(same[0], [X[0, 0], X[1, 1], X[1, 2]])


def test_resample_validation():
    with pytest.raises(ShapeError, match="n_frames"):
        resample(np.ones((3, 2)), 0)
    with pytest.raises(ShapeError, match="n_frames"):
        resample(np.ones((3, 2)), 2.5)
    with pytest.raises(ShapeError, match="non-finite"):
        resample([[np.nan]], 3)
    with pytest.raises(ShapeError, match="rate_columns"):
        resample(np.ones((3, 2)), 3, rate_columns=[5])
    with pytest.raises(ShapeError, match="frame times"):
        sample_frames(np.ones((3, 2)), [[0.5]])


def test_flat_pose_vector_length_and_rates():
    rng = np.random.default_rng(2)
    P = rng.normal(size=(40, 3 * 5 + 4))
    v = flat_pose_vector(P, 20)
    assert v.shape == (20 * 19,)
    V = v.reshape(20, 19)
    np.testing.assert_allclose(V[:, :16], resample(P[:, :16], 20))
    assert V[1:, 16:].sum(axis=0) == pytest.approx(P[1:, 16:].sum(axis=0))
    assert flat_pose_vector(P, 20, columns="content").shape == (20 * 15,)
    with pytest.raises(ShapeError, match="3J"):
        flat_pose_vector(np.ones((4, 6)), 3)


# --------------------------------------------------------------------------- warps


def test_path_timings_take_midpoints_of_flat_runs():
    # X_i holds frame 1 for three steps while X_j moves on
    n0, n1 = path_timings([[0, 0], [1, 0], [1, 1], [1, 2], [2, 3], [3, 3]])
    assert n0.tolist() == [0.0, 2.0, 4.0, 5.0]
    # X_j holds frame 0 and frame 3 for two steps each, first and last runs alike
    assert n1.tolist() == [0.5, 2.0, 3.0, 4.5]


def test_warp_speed_stays_bounded_across_a_long_held_first_frame():
    # X_i holds its first frame while X_j plays 20 frames, then both move together
    w = [[0, q] for q in range(20)] + [[p, 19 + p] for p in range(1, 41)]
    s_i, s_j = space_time_warp(w, 0.5)
    assert np.diff(s_j).max() < 10.5  # half the run, never the whole run in one frame
    assert np.all(np.diff(s_i) >= 0)


@pytest.mark.parametrize("seed", range(4))
def test_timings_solve_the_sec5_equations(seed):
    Xi, Xj = smooth_pair(seed)
    _, w = dtw.ssd_path(Xi, Xj)
    n0, n1 = path_timings(w)
    grid = np.arange(len(w))
    np.testing.assert_allclose(np.interp(n0, grid, w[:, 0]), np.arange(len(Xi)))
    np.testing.assert_allclose(np.interp(n1, grid, w[:, 1]), np.arange(len(Xj)))
    assert np.all(np.diff(n0) >= 1.0) and np.all(np.diff(n1) >= 1.0)


@pytest.mark.parametrize("alpha", [-1.0, -0.25, 0.0, 0.3, 1.0, 1.25, 2.0])
def test_warps_are_monotone_and_in_range(alpha):
    for seed in range(3):
        Xi, Xj = smooth_pair(seed, Ti=30 + 20 * seed, Tj=90 - 15 * seed)
        _, w = dtw.ssd_path(Xi, Xj)
        s_i, s_j = space_time_warp(w, alpha)
        T = max(2, round((1 - alpha) * len(Xi) + alpha * len(Xj)))
        assert s_i.shape == s_j.shape == (T,)
        assert np.all(np.diff(s_i) >= 0) and np.all(np.diff(s_j) >= 0)
        assert 0 <= s_i.min() and s_i.max() <= len(Xi) - 1
        assert 0 <= s_j.min() and s_j.max() <= len(Xj) - 1
        # the warp advances: neither fragment is frozen for the whole blend
        assert s_i[-1] > s_i[0] and s_j[-1] > s_j[0]


def gait_pair(Ti: int = 160, Tj: int = 290, steps_i: int = 10, steps_j: int = 10):
    """Two 'walks' of a foot-like coordinate: the same step shape at different cadences.

    Each is a smooth periodic swing (a sharp forward stroke, a slow stance) plus a steady
    forward travel; ``steps_j > steps_i`` gives X_j steps that X_i does not have.
    """

    def make(T, steps, amp):
        phase = 2 * np.pi * steps * np.arange(T) / T
        swing = np.sin(phase) + 0.4 * np.sin(2 * phase + 0.5)
        travel = np.arange(T) * (40.0 / T)
        return np.stack([amp * swing, 0.3 * amp * np.cos(phase), travel], axis=1)

    return make(Ti, steps_i, 1.0), make(Tj, steps_j, 0.8)


def p95_jerk(X) -> float:
    """95th percentile of the per-frame third difference (columns as one joint's x, y, z)."""
    return float(np.percentile(frame_jerk(np.asarray(X)[:, None, :], 1.0), 95))


@pytest.mark.parametrize("alpha", [0.25, 0.5, 0.75])
def test_blend_of_two_cadences_is_as_smooth_as_its_seeds(alpha):
    # one take 1.8 times slower: the DTW path is a staircase of diagonal steps and held runs;
    # playing its corners switches each take's rate between 0 and 2 within a frame
    Xi, Xj = gait_pair()
    _, w = dtw.ssd_path(Xi[:, :2], Xj[:, :2])
    assert (np.diff(w[:, 0]) == 0).sum() > 50  # the staircase is there
    Y = space_time_interpolate(Xi, Xj, alpha, w)
    assert p95_jerk(Y) <= 1.25 * max(p95_jerk(Xi), p95_jerk(Xj))


@pytest.mark.parametrize("alpha", [0.25, 0.5, 0.75])
def test_a_long_held_run_is_not_swept_through_in_a_few_frames(alpha):
    # X_j has one step cycle more than X_i: the path holds X_i while X_j plays it (60 frames)
    w = ([[p, p] for p in range(30)] + [[29, 30 + q] for q in range(60)]
         + [[29 + p, 89 + p] for p in range(1, 41)])  # fmt: skip
    s_i, s_j = space_time_warp(w, alpha)
    assert np.all(np.diff(s_i) > 0) and np.all(np.diff(s_j) > 0)
    # X_j's rate stays within MAX_WARP_SLOPE times X_i's (with the timing's length factor),
    # not the 5-20 frames per output frame of a run swept through in a few frames ...
    assert np.diff(s_j).max() < time_warp.MAX_WARP_SLOPE and np.diff(s_i).max() < 1.0
    # ... and changes gradually: no corner switches a rate within one frame
    assert np.abs(np.diff(s_j, n=2)).max() < 1.5 and np.abs(np.diff(s_i, n=2)).max() < 0.2


def test_warp_curve_fits_the_path_and_is_strictly_increasing():
    Xi, Xj = gait_pair(Ti=120, Tj=200, steps_i=6, steps_j=7)
    _, w = dtw.ssd_path(Xi[:, :2], Xj[:, :2])
    p, q = warp_curve(w)
    Ti, Tj = len(Xi), len(Xj)
    c = np.arange(Ti + Tj - 1)
    assert p.shape == q.shape == c.shape
    np.testing.assert_allclose(p + q, c, atol=1e-9)
    assert (p[0], q[0]) == (0.0, 0.0) and p[-1] == Ti - 1 and q[-1] == pytest.approx(Tj - 1)
    dp, dq = np.diff(p), np.diff(q)
    assert dp.min() > 0 and dq.min() > 0
    assert (dq / dp).max() <= time_warp.MAX_WARP_SLOPE + 1e-9
    assert (dp / dq).max() <= time_warp.MAX_WARP_SLOPE + 1e-9
    # the swapped pair gives the mirror image
    p2, q2 = warp_curve(w[:, ::-1])
    np.testing.assert_allclose(p2, q, atol=1e-9)
    np.testing.assert_allclose(q2, p, atol=1e-9)
    # a path without long runs is followed to within a few frames
    _, w = dtw.ssd_path(*smooth_pair(2, Ti=60, Tj=85))
    p, _ = warp_curve(w)
    assert np.abs(p[w.sum(axis=1)] - w[:, 0]).max() < 3.0
    # the diagonal is kept exactly, and a one-frame take needs no fit
    p, q = warp_curve([[k, k] for k in range(20)])
    np.testing.assert_allclose(p, np.arange(39) / 2.0, atol=1e-9)
    p, q = warp_curve([[0, k] for k in range(5)])
    assert p.tolist() == [0.0] * 5 and q.tolist() == [0.0, 1.0, 2.0, 3.0, 4.0]


def test_warp_on_a_pathological_path_stays_monotone():
    # X_i pauses for the whole of X_j except the last step, then X_j pauses
    w = [[0, q] for q in range(40)] + [[p, 39] for p in range(1, 40)]
    for alpha in ALPHAS:
        s_i, s_j = space_time_warp(w, alpha)
        assert np.all(np.diff(s_i) >= 0) and np.all(np.diff(s_j) >= 0)
        assert np.isfinite(s_i).all() and np.isfinite(s_j).all()


# --------------------------------------------------------------------------- interpolation


@pytest.mark.parametrize("seed", range(4))
def test_alpha_zero_and_one_give_the_seeds(seed):
    Xi, Xj = smooth_pair(seed)
    np.testing.assert_allclose(space_time_interpolate(Xi, Xj, 0.0), Xi, atol=1e-12)
    np.testing.assert_allclose(space_time_interpolate(Xi, Xj, 1.0), Xj, atol=1e-12)


@pytest.mark.parametrize("alpha", [-0.25, 0.2, 0.5, 0.77, 1.25])
def test_swapping_the_seeds_mirrors_alpha(alpha):
    Xi, Xj = smooth_pair(7)
    _, w = dtw.ssd_path(Xi, Xj)
    a = space_time_interpolate(Xi, Xj, alpha, w)
    b = space_time_interpolate(Xj, Xi, 1 - alpha, w[:, ::-1])
    np.testing.assert_allclose(a, b, atol=1e-9)
    # without a given path the optimal path of the swapped pair is the transposed one
    np.testing.assert_allclose(space_time_interpolate(Xj, Xi, 1 - alpha), a, atol=1e-9)


def test_length_is_the_interpolated_length():
    Xi, Xj = smooth_pair(1, Ti=40, Tj=100)
    for alpha, T in [(0.0, 40), (0.25, 55), (0.5, 70), (1.0, 100), (-0.25, 25), (1.25, 115)]:
        assert space_time_interpolate(Xi, Xj, alpha).shape == (T, Xi.shape[1])
    short = space_time_interpolate(np.ones((2, 1)), np.ones((3, 1)), -1.0)
    assert short.shape == (2, 1)  # never fewer than 2 frames


def test_continuous_in_alpha():
    Xi, Xj = smooth_pair(3, Ti=50, Tj=50)  # equal lengths: T_alpha constant
    _, w = dtw.ssd_path(Xi, Xj)
    base = space_time_interpolate(Xi, Xj, 0.4, w)
    scale = np.abs(np.vstack([Xi, Xj])).max()
    for delta in (1e-2, 1e-3, 1e-4):
        moved = space_time_interpolate(Xi, Xj, 0.4 + delta, w)
        assert moved.shape == base.shape
        assert np.abs(moved - base).max() < 40 * delta * scale
    # and the change vanishes with delta
    d1 = np.abs(space_time_interpolate(Xi, Xj, 0.4 + 1e-6, w) - base).max()
    assert d1 < 1e-4 * scale


def test_interpolates_timing_between_the_seeds():
    """A pulse at 30% of X_i and at 70% of X_j lands in between at alpha = 0.5."""
    t_i = np.linspace(0, 1, 80)
    t_j = np.linspace(0, 1, 80)
    Xi = np.exp(-(((t_i - 0.3) / 0.05) ** 2))[:, None]
    Xj = np.exp(-(((t_j - 0.7) / 0.05) ** 2))[:, None]
    peak = np.argmax(space_time_interpolate(Xi, Xj, 0.5)[:, 0]) / 79
    assert 0.4 < peak < 0.6


@pytest.mark.parametrize("alpha", [-0.25, -0.1, 1.1, 1.25])
def test_extrapolated_blends_are_finite_with_bounded_velocities(alpha):
    for seed in range(4):
        Xi, Xj = smooth_pair(seed, Ti=45 + 10 * seed, Tj=110 - 10 * seed)
        Y = space_time_interpolate(Xi, Xj, alpha)
        assert np.isfinite(Y).all()
        seed_speed = max(np.abs(np.diff(Xi, axis=0)).max(), np.abs(np.diff(Xj, axis=0)).max())
        assert np.abs(np.diff(Y, axis=0)).max() < 4 * seed_speed
        assert np.abs(Y).max() < 2 * np.abs(np.vstack([Xi, Xj])).max()


def test_rate_columns_follow_the_warp():
    """Distance travelled: a constant speed of 1 per frame in X_i and 2 in X_j."""
    Xi = np.ones((40, 1))
    Xj = np.full((40, 1), 2.0)
    _, w = dtw.ssd_path(np.zeros((40, 1)), np.zeros((40, 1)))
    for alpha in (0.0, 0.5, 1.0):
        Y = space_time_interpolate(Xi, Xj, alpha, w, rate_columns=[0])
        assert Y[1:, 0].sum() == pytest.approx(39 * (1 + alpha))
    # a slower take covering the same distance: the blend covers the distance between
    # its warped start and end times, whatever the warp
    slow = np.full((118, 1), 39.0 / 117.0)
    ramp = np.linspace(0, 1, 40)[:, None]
    _, w = dtw.ssd_path(ramp, np.linspace(0, 1, 118)[:, None] ** 2)
    for alpha in (0.25, 0.5, 0.75):
        Y = space_time_interpolate(Xi, slow, alpha, w, rate_columns=[0])
        s_i, s_j = space_time_warp(w, alpha)
        expected = (1 - alpha) * (s_i[-1] - s_i[0]) + alpha * (s_j[-1] - s_j[0]) * 39 / 117
        assert Y[1:, 0].sum() == pytest.approx(expected)
        assert expected > 30


def test_validation_errors():
    Xi, Xj = smooth_pair(0, Ti=10, Tj=12)
    with pytest.raises(ShapeError, match="same number of columns"):
        space_time_interpolate(Xi, Xj[:, :3], 0.5)
    with pytest.raises(MotionError, match="alpha"):
        space_time_interpolate(Xi, Xj, float("nan"))
    with pytest.raises(MotionError, match="alpha"):
        space_time_interpolate(Xi, Xj, 3.0)
    with pytest.raises(MotionError, match="alpha"):
        space_time_interpolate(Xi, Xj, "half")
    _, w = dtw.ssd_path(Xi, Xj)
    with pytest.raises(ShapeError, match="eq. 4"):
        space_time_interpolate(Xi, Xj, 0.5, w[1:])
    bad = w.copy()
    bad[3] = bad[2]
    with pytest.raises(ShapeError, match="eq. 5"):
        space_time_interpolate(Xi, Xj, 0.5, bad)
    with pytest.raises(ShapeError, match="integer"):
        space_time_interpolate(Xi, Xj, 0.5, w + 0.5)
    with pytest.raises(ShapeError, match=r"\(L, 2\)"):
        space_time_warp(np.zeros(4, dtype=int), 0.5)


def test_blend_of_200_frames_is_fast():
    rng = np.random.default_rng(0)
    Xi = np.cumsum(rng.normal(size=(200, 70)), axis=0)
    Xj = np.cumsum(rng.normal(size=(200, 70)), axis=0)
    space_time_interpolate(Xi, Xj, 0.3)  # compile / warm up
    import time

    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        space_time_interpolate(Xi, Xj, 0.3)
        times.append(time.perf_counter() - t0)
    assert min(times) < 0.05  # target 5 ms; generous bound for a shared machine


@pytest.mark.parametrize("module", [resampling, time_warp])
def test_doctests(module):
    result = doctest.testmod(module)
    assert result.attempted > 0 and result.failed == 0


# --------------------------------------------------------------------------- charts, motions

TINY_BVH = """HIERARCHY
ROOT {root}
{{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT a
  {{
    OFFSET 0 10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {{
      OFFSET 0 5 0
    }}
  }}
  JOINT b
  {{
    OFFSET 0 -10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {{
      OFFSET 0 -5 0
    }}
  }}
}}
MOTION
Frames: {n}
Frame Time: 0.0333333
{rows}
"""


def tiny_motion(root: str = "hips", n: int = 12, seed: int = 0):
    rng = np.random.default_rng(seed)
    rows = []
    for k in range(n):
        vals = [k * 1.5, 90 + np.sin(k / 3), 0.2 * k] + list(rng.uniform(-30, 30, 3))
        vals += list(170 + rng.uniform(-5, 5, 3)) + list(rng.uniform(-20, 20, 3))
        rows.append(" ".join(f"{v:.4f}" for v in vals))
    return bvh.parse(TINY_BVH.format(root=root, n=n, rows="\n".join(rows)))


def test_charts_round_trip_and_stay_small_near_180_degrees():
    m1, m2 = tiny_motion(seed=1), tiny_motion(seed=2)
    P1, P2 = pose.encode(m1), pose.encode(m2)
    C = joint_charts([P1, P2])
    assert C.shape == (3, 3, 3)
    np.testing.assert_allclose(
        C @ np.swapaxes(C, -1, -2), np.broadcast_to(np.eye(3), C.shape), atol=1e-12
    )
    Q1 = to_chart(P1, C)
    np.testing.assert_allclose(Q1[:, 9:], P1[:, 9:])  # root columns untouched
    assert np.abs(Q1[:, :9]).max() < 1.5  # joint a sits near 170-175 degrees in absolute terms
    back = from_chart(Q1, C)
    R_back = expmap_to_matrix(back[:, :9].reshape(-1, 3, 3))
    R_orig = expmap_to_matrix(P1[:, :9].reshape(-1, 3, 3))
    np.testing.assert_allclose(R_back, R_orig, atol=1e-10)
    with pytest.raises(ShapeError, match="charts"):
        to_chart(P1, C[:2])


def test_blend_motions_checks_skeletons():
    with pytest.raises(SkeletonMismatch):
        blend_motions(tiny_motion("hips"), tiny_motion("pelvis"), 0.5)
    with pytest.raises(ShapeError, match="Motion"):
        blend_motions(tiny_motion(), np.zeros((3, 3)), 0.5)


def test_blend_motions_endpoints_on_a_tiny_skeleton():
    m1, m2 = tiny_motion(n=12, seed=3), tiny_motion(n=17, seed=4)
    b0 = blend_motions(m1, m2, 0.0)
    np.testing.assert_allclose(forward_kinematics(b0), forward_kinematics(m1), atol=1e-8)
    b1 = blend_motions(m1, m2, 1.0)
    assert b1.n_frames == 17
    np.testing.assert_allclose(pose.encode(b1)[1:, :], pose.encode(m2)[1:, :], atol=1e-8)


WALK_PAIRS = [
    ("normal_001", "sad_002"),  # 12 steps against 14: an 81-frame held run
    ("happy_001", "sad_001"),
    ("happy_002", "sad_002"),  # 10 against 14
    ("angry_001", "old_001"),
    ("proud_002", "tired_002"),
]


@pytest.mark.realdata
@pytest.mark.parametrize(("a", "b"), WALK_PAIRS)
def test_walk_blends_are_as_smooth_as_the_rougher_seed(bandai_dir, a, b):
    mi, mj = (bvh.parse((bandai_dir / f"dataset-1_walk_{n}.bvh").read_text()) for n in (a, b))
    fk_i, fk_j = forward_kinematics(mi), forward_kinematics(mj)
    p95 = max(np.percentile(frame_jerk(fk, mi.fps), 95) for fk in (fk_i, fk_j))
    rms = max(jerk(fk, mi.fps) for fk in (fk_i, fk_j))
    for alpha in (0.25, 0.5, 0.75):
        fk = forward_kinematics(blend_motions(mi, mj, alpha))
        assert np.percentile(frame_jerk(fk, mi.fps), 95) <= 1.25 * p95, alpha
        assert jerk(fk, mi.fps) <= 1.25 * rms, alpha  # nor a few frames of sweep


@pytest.fixture(scope="module")
def walks(bandai_dir):
    names = ["dataset-1_walk_normal_001", "dataset-1_walk_angry_001"]
    return [bvh.parse((bandai_dir / f"{n}.bvh").read_text()) for n in names]


@pytest.mark.realdata
def test_blends_of_real_walks(walks):
    mi, mj = walks
    fk_i, fk_j = forward_kinematics(mi), forward_kinematics(mj)
    names = list(mi.skeleton.names)
    hips, foot, head = names.index("Hips"), names.index("Foot_L"), names.index("Head")
    seed_speed = max(np.linalg.norm(np.diff(fk, axis=0), axis=-1).max() for fk in (fk_i, fk_j))
    np.testing.assert_allclose(forward_kinematics(blend_motions(mi, mj, 0.0)), fk_i, atol=1e-6)
    travel_j = np.linalg.norm(fk_j[-1, hips, [0, 2]] - fk_j[0, hips, [0, 2]])
    for alpha in (-0.25, 0.3, 0.5, 1.0, 1.25):
        m = blend_motions(mi, mj, alpha)
        assert m.n_frames == round((1 - alpha) * mi.n_frames + alpha * mj.n_frames)
        fk = forward_kinematics(m)
        assert np.isfinite(fk).all()
        # legs stay under the body (an exponential-map branch mix-up would swing them up)
        assert np.all(fk[:, foot, 1] < fk[:, hips, 1] - 40)
        assert np.all(fk[:, head, 1] > fk[:, hips, 1] + 30)
        # bounded joint speeds: the weights' magnitudes times twice the seeds' top speed
        # (the DTW warp speeds up across held frames, so some excess is expected)
        speed = np.linalg.norm(np.diff(fk, axis=0), axis=-1).max()
        assert speed < (abs(1 - alpha) + abs(alpha)) * 2.0 * seed_speed
        if alpha == 1.0:
            travel = np.linalg.norm(fk[-1, hips, [0, 2]] - fk[0, hips, [0, 2]])
            assert travel == pytest.approx(travel_j, rel=1e-6)
