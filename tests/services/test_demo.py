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


# ---------------------------------------------------------------- seeding the database


def _counts(session) -> tuple[int, int, int, int]:
    import sqlalchemy as sa

    from app.tables import Fragment, Job, Label, Take

    session.rollback()
    session.expire_all()
    return tuple(
        int(session.scalar(sa.select(sa.func.count()).select_from(m)))
        for m in (Take, Fragment, Label, Job)
    )


def test_seed_if_empty_is_quick_and_idempotent(session, session_factory, test_settings):
    import time

    from app.services.demo import seed_demo_if_empty

    settings = test_settings.model_copy(update={"seed_demo": True})
    t0 = time.perf_counter()
    out = seed_demo_if_empty(session_factory, settings)
    elapsed = time.perf_counter() - t0
    assert out["takes"] == 12 and out["fragments"] == 60 and out["estimates"] == 60
    assert elapsed < 10.0, f"seeding took {elapsed:.1f} s"
    assert _counts(session) == (12, 60, 60, 1)
    assert seed_demo_if_empty(session_factory, settings) is None  # not empty any more
    assert _counts(session) == (12, 60, 60, 1)
    assert seed_demo_if_empty(session_factory, test_settings) is None  # seed_demo off


def test_seed_skips_takes_already_stored(session):
    from app.services.demo import seed_demo

    first = seed_demo(session, n_performers=2, enqueue=False)
    again = seed_demo(session, n_performers=3, enqueue=False)
    assert (first["takes"], again["takes"], again["skipped"]) == (2, 1, 2)
    assert _counts(session)[:3] == (3, 15, 15)


def test_estimates_are_marked_as_such(session):
    import sqlalchemy as sa

    from app.services.demo import seed_demo
    from app.tables import Label

    seed_demo(session, n_performers=2, enqueue=False)
    labels = list(session.scalars(sa.select(Label)))
    assert {lab.source for lab in labels} == {"estimate"}
    assert {lab.annotator_id for lab in labels} == {None}
    values = np.array([[lab.flow, lab.weight, lab.time] for lab in labels])
    assert np.all(np.abs(values) <= 3.0) and values.std(axis=0).min() > 0.1


@pytest.mark.slow
def test_prepared_demo_is_ready_for_training_and_transfer(
    session, session_factory, test_settings
):
    """The background preparation: 5 content clusters = the actions, blends, an active model."""
    from collections import Counter

    import sqlalchemy as sa

    from app.services.demo import reset_demo, seed_demo
    from app.tables import Blend, Fragment, TrainedModel
    from tests.ml_data import assert_succeeded, run_jobs

    seed_demo(session, blends=40)
    assert_succeeded(run_jobs(session_factory, test_settings, session))
    pairs = Counter((f.cluster, f.action) for f in session.scalars(sa.select(Fragment)))
    assert len(pairs) == 5 and set(pairs.values()) == {12}  # clusters recover the actions
    assert session.scalar(sa.select(sa.func.count()).select_from(Blend)) == 40
    model = session.scalar(sa.select(TrainedModel))
    assert model.active and model.decision["label_sources"]["estimate"] > 0

    out = reset_demo(session_factory, test_settings, n_performers=3, blends=10)
    assert out["removed"]["takes"] == 12 and out["removed"]["models"] == 1
    assert out["seeded"]["takes"] == 3
    counts = _counts(session)
    assert counts[:3] == (3, 15, 15)
    assert session.scalar(sa.select(sa.func.count()).select_from(Blend)) == 0


def test_demo_command_seeds_and_resets(tmp_path, monkeypatch, capsys):
    from app.cli import main
    from app.settings import get_settings

    monkeypatch.setenv("MOTIONSTYLE_VAR_DIR", str(tmp_path / "var"))
    monkeypatch.setenv("MOTIONSTYLE_DATABASE_URL", "")
    get_settings.cache_clear()
    try:
        assert main(["demo"]) == 0
        assert "12 takes, 60 fragments and 60 Effort estimates" in capsys.readouterr().out
        assert main(["demo"]) == 0
        assert "12 already there" in capsys.readouterr().out
        assert main(["demo", "--reset"]) == 0
        out = capsys.readouterr().out
        assert "removed 12 takes, 60 fragments" in out and "12 takes, 60 fragments" in out
    finally:
        get_settings.cache_clear()
