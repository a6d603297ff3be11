"""Gait cycles from foot contacts: a procedural walker, the demo figure, Bandai takes."""

from __future__ import annotations

import numpy as np
import pytest

from app.demo.figure import PerformerStyle, perform_phrase
from app.motion import bvh, gait, quality
from app.motion.errors import MotionError
from app.motion.ik import find_leg_chains
from app.motion.kinematics import forward_kinematics
from app.motion.skeleton import Joint, Motion, Skeleton
from tests.walker import standing, walker, walker_strikes

FPS = 30.0
PERIOD = 1.2


@pytest.fixture(scope="module")
def walk() -> Motion:
    return walker(n_strides=6, period_s=PERIOD)


def test_strides_of_a_walker_start_at_heel_strikes_and_tile_the_walk(walk):
    cycles = gait.find_gait_cycles(walk)
    strikes = walker_strikes(walk, period_s=PERIOD)
    assert len(cycles) == len(strikes) - 1 == 5
    assert {c.foot for c in cycles} == {"left"}  # a tie between the feet goes to the left
    for c, s in zip(cycles, strikes, strict=False):
        assert abs(c.start - s) <= 2
        assert c.unit == "stride"
        assert abs(c.n_frames - PERIOD * FPS) <= 1
        assert c.confidence > 0.9
    assert all(a.end == b.start for a, b in zip(cycles, cycles[1:], strict=False))


def test_steps_alternate_feet_and_take_half_a_stride(walk):
    steps = gait.find_gait_cycles(walk, unit="step")
    assert len(steps) == 11
    assert [c.foot for c in steps] == ["left", "right"] * 5 + ["left"]
    assert all(abs(c.n_frames - PERIOD * FPS / 2) <= 1 for c in steps)
    assert all(a.end == b.start for a, b in zip(steps, steps[1:], strict=False))
    assert [c.start for c in gait.find_gait_cycles(walk, unit="step", foot="right")] == [
        c.start for c in steps if c.foot == "right"
    ]


def test_foot_option_chooses_one_foot_or_both(walk):
    right = gait.find_gait_cycles(walk, foot="right")
    both = gait.find_gait_cycles(walk, foot="both")
    assert len(right) == 5 and {c.foot for c in right} == {"right"}
    assert len(both) == 10
    assert [c.start for c in both] == sorted(c.start for c in both)
    assert gait.find_gait_cycles(walk, foot="nobody") == []


def test_standing_and_marking_time_have_no_cycles():
    in_place = walker(step_cm=0.0)
    assert gait.gait_events(in_place).strikes["left"].size >= 5  # the feet do strike
    for motion in (standing(), in_place):
        assert gait.find_gait_cycles(motion) == []
        assert gait.find_gait_cycles(motion, unit="step") == []


def test_a_standing_start_is_not_a_strike():
    m = walker(n_strides=4, lead_in_s=1.0)
    cycles = gait.find_gait_cycles(m)
    assert len(cycles) == 3
    assert cycles[0].start >= 30
    assert abs(cycles[0].start - walker_strikes(m, lead_in_s=1.0)[0]) <= 2


def test_duration_bounds():
    slow = walker(n_strides=4, period_s=2.0)
    assert len(gait.find_gait_cycles(slow)) == 3
    assert gait.find_gait_cycles(slow, max_duration=1.5) == []
    assert len(gait.find_gait_cycles(slow, unit="step", max_duration=1.5)) == 7
    assert gait.find_gait_cycles(slow, min_duration=2.5) == []
    with pytest.raises(MotionError, match="min_duration <= max_duration"):
        gait.find_gait_cycles(slow, min_duration=2.0, max_duration=1.0)
    with pytest.raises(MotionError, match="unit must be one of stride, step"):
        gait.find_gait_cycles(slow, unit="hop")


def test_durations_are_in_seconds_at_any_frame_rate():
    fast = walker(n_strides=4, fps=60.0)
    cycles = gait.find_gait_cycles(fast)
    assert len(cycles) == 3
    assert all(abs(c.n_frames / 60.0 - PERIOD) <= 1 / 30 for c in cycles)


def test_an_irregular_stride_has_lower_confidence():
    a = walker(n_strides=3, period_s=1.2)
    b = walker(n_strides=3, period_s=2.0)
    # join a long-stride walk onto a short-stride one, continuing its path
    tb = b.translations.copy()
    tb[:, 0, 2] += a.translations[-1, 0, 2] - tb[0, 0, 2] + (a.translations[-1, 0, 2]
                                                            - a.translations[-2, 0, 2])
    m = Motion(a.skeleton, a.frame_time, np.concatenate([a.rotations, b.rotations]),
               np.concatenate([a.translations, tb]))
    cycles = gait.find_gait_cycles(m, foot="both")
    long = [c for c in cycles if c.n_frames > 50]
    short = [c for c in cycles if c.n_frames < 40]
    assert long and short
    assert max(c.confidence for c in long) < 1.0


def test_the_demo_phrase_and_its_bow_have_no_strides():
    phrase = perform_phrase(PerformerStyle())
    assert gait.find_gait_cycles(phrase.motion) == []
    (start, end), = [(a, b) for a, b, act in phrase.segments if act == "bow"]
    bow = phrase.motion.slice(start, end)
    assert gait.find_gait_cycles(bow) == []
    assert gait.find_gait_cycles(bow, unit="step") == []


def test_a_skeleton_without_legs_has_no_cycles():
    skel = Skeleton((
        Joint("root", -1, (0, 0, 0), ("Xposition", "Yposition", "Zposition")),
        Joint("a", 0, (0, 10, 0)),
        Joint("b", 1, (0, 10, 0)),
    ))
    F = 60
    tra = np.broadcast_to(skel.offsets, (F, 3, 3)).copy()
    tra[:, 0, 2] = np.arange(F)
    m = Motion(skel, 1 / FPS, np.zeros((F, 3, 3)), tra)
    assert gait.gait_events(m).strikes == {}
    assert gait.find_gait_cycles(m) == []


def test_not_a_motion():
    with pytest.raises(MotionError, match="needs a Motion"):
        gait.gait_events(np.zeros((3, 3)))


# --- Bandai takes -------------------------------------------------------------------------


def _foot_lifts(m: Motion) -> int:
    """Steps counted from ankle heights alone: each rise of an ankle above its floor by
    8 % of the figure scale (about 6 cm) is one swing, and every swing ends in a step."""
    p = forward_kinematics(m)
    feet = [leg.ankle for leg in find_leg_chains(m.skeleton)]
    scale = quality.figure_scale(m, p, feet)
    n = 0
    for a in feet:
        up = p[:, a, 1] - np.percentile(p[:, a, 1], 5) > 0.08 * scale
        n += int((up[1:] & ~up[:-1]).sum())
    return n


@pytest.mark.realdata
def test_bandai_walks_stride_count_matches_steps_and_durations_are_regular(bandai_dir):
    checked = 0
    for path in sorted(bandai_dir.glob("dataset-1_walk_*.bvh")):
        m = bvh.parse(path.read_text())
        if m.duration < 3.0:  # walk_normal_002 is one second long
            continue
        steps = _foot_lifts(m)
        strides = gait.find_gait_cycles(m)
        assert 9 <= steps <= 22, path.name
        # the busier foot steps ceil(steps / 2) times: one stride fewer
        assert abs(len(strides) - (np.ceil(steps / 2) - 1)) <= 1, (path.name, steps)
        d = np.array([c.n_frames for c in strides]) / m.fps
        assert d.std() / d.mean() < 0.25, path.name
        assert np.all((0.6 < d) & (d < 2.5)), path.name
        assert all(a.end == b.start for a, b in zip(strides, strides[1:], strict=False)), path.name
        assert abs(len(gait.find_gait_cycles(m, unit="step")) - (steps - 1)) <= 1, path.name
        checked += 1
    assert checked >= 25


@pytest.mark.realdata
@pytest.mark.parametrize("action", ["bow", "bye"])
def test_bandai_bows_and_byes_have_no_cycles(bandai_dir, action):
    paths = sorted(bandai_dir.glob(f"dataset-1_{action}_*.bvh"))
    assert len(paths) == 15
    for path in paths:
        m = bvh.parse(path.read_text())
        assert gait.find_gait_cycles(m) == [], path.name
        assert gait.find_gait_cycles(m, unit="step") == [], path.name
