"""The generated demo corpus: shape, determinism and the figure's physical plausibility."""

from __future__ import annotations

import numpy as np
import pytest

from app.demo.corpus import N_PERFORMERS, demo_corpus, figure_quality
from app.demo.figure import ACTIONS, PerformerStyle, demo_skeleton, perform_phrase
from app.motion import bvh


@pytest.fixture(scope="module")
def corpus():
    return demo_corpus()


def test_skeleton_is_an_articulated_figure_with_a_translating_root():
    skel = demo_skeleton()
    assert 17 <= skel.n_joints <= 20
    root = skel.joints[0]
    assert root.parent == -1
    assert root.position_axes == (0, 1, 2)
    assert all(j.position_axes == () for j in skel.joints[1:])


def test_twelve_performers_five_contiguous_fragments_each(corpus):
    assert len(corpus) == N_PERFORMERS == 12
    for take in corpus:
        assert [f[2] for f in take.fragments] == list(ACTIONS)
        starts = [f[0] for f in take.fragments]
        ends = [f[1] for f in take.fragments]
        assert starts[0] == 0 and ends[-1] == take.motion.n_frames
        assert starts[1:] == ends[:-1]
    assert len({t.performer for t in corpus}) == 12


def test_generation_is_deterministic(corpus):
    again = demo_corpus(n_performers=3)
    for a, b in zip(corpus[:3], again, strict=True):
        assert a.bvh_text == b.bvh_text
        assert a.fragments == b.fragments


def test_performers_differ_in_timing_and_amplitude(corpus):
    lengths = {t.motion.n_frames for t in corpus}
    assert len(lengths) >= 10
    # wave height: the right hand's peak height differs with amplitude
    small = perform_phrase(PerformerStyle(amplitude=0.7))
    large = perform_phrase(PerformerStyle(amplitude=1.2))
    assert not np.allclose(small.motion.rotations, large.motion.rotations)


def test_abrupt_performer_has_more_jerk_than_fluid_one():
    def jerk(style):
        rot = perform_phrase(style).motion.rotations
        return float(np.abs(np.diff(rot, n=3, axis=0)).mean())

    fluid = jerk(PerformerStyle(smoothness=1.0))
    abrupt = jerk(PerformerStyle(smoothness=0.0))
    assert abrupt > 1.5 * fluid


def test_bvh_reread_keeps_bones_constant_and_feet_on_the_ground(corpus):
    for take in corpus:
        motion = bvh.parse(take.bvh_text)
        q = figure_quality(motion)
        assert q["bone_length_error_cm"] < 1e-6, take.performer
        assert q["min_foot_height_cm"] > -0.05, take.performer  # never below the floor
        assert q["max_support_height_cm"] < 0.05, take.performer  # one foot always down
        assert q["max_foot_height_cm"] > 5.0, take.performer  # the step lifts a foot


def test_bad_style_is_refused():
    with pytest.raises(ValueError, match="smoothness"):
        PerformerStyle(smoothness=1.5)
    with pytest.raises(ValueError, match="n_performers"):
        demo_corpus(n_performers=13)
