"""Blend generation: content-matched pairs, alpha range, reuse on re-run, chunks, validation."""

from __future__ import annotations

import pytest
import sqlalchemy as sa

from app.errors import Conflict, InvalidInput, NotFound
from app.motion import bvh
from app.motion.time_warp import blend_length
from app.services import blends, matching
from app.services.motion_views import load_item_motion
from app.style.blend_plan import MIN_BLEND_FRAMES, plan_blends
from app.tables import Blend, ContentMatch, Fragment, Job, Label
from tests.factories import FragmentFactory, TakeFactory
from tests.ml_data import assert_succeeded, count, run_jobs, seed_small


@pytest.fixture
def matched(session, session_factory, test_settings):
    seed_small(session)
    matching.enqueue_matching(session, n_clusters=5)
    assert_succeeded(run_jobs(session_factory, test_settings))
    return session


def _blends(session) -> list[Blend]:
    session.rollback()
    session.expire_all()
    return list(session.scalars(sa.select(Blend).order_by(Blend.id)))


def test_generates_matched_blends_in_the_alpha_range(matched, session_factory, test_settings):
    session = matched
    blends.enqueue_blend_generation(session, count=12, alpha_min=-0.2, alpha_max=1.1, seed=3)
    jobs = run_jobs(session_factory, test_settings)
    assert_succeeded(jobs)
    rows = _blends(session)
    assert len(rows) == jobs[-1].result["n_blends"] == 12
    frag = {f.id: f for f in session.scalars(sa.select(Fragment))}
    for b in rows:
        assert -0.2 <= b.alpha <= 1.1
        assert frag[b.fragment_i_id].cluster == frag[b.fragment_j_id].cluster
        assert b.fragment_i_id < b.fragment_j_id
        assert b.method == "space_time" and b.seed == 3
        assert {"foot_skating", "jitter", "flag_reasons"} <= set(b.quality)
        assert b.flagged == bool(b.quality["flag_reasons"])
        motion = load_item_motion(session, "blend", b.id)
        assert motion.n_frames == b.n_frames
        assert bvh.parse(bvh.dumps(motion)).n_frames == b.n_frames
    # the blend length interpolates the sources' lengths (T = (1 - a) Ti + a Tj, roughly)
    b = rows[0]
    ti, tj = frag[b.fragment_i_id].n_frames, frag[b.fragment_j_id].n_frames
    assert abs(b.n_frames - ((1 - b.alpha) * ti + b.alpha * tj)) <= 0.2 * max(ti, tj) + 2


def test_rerun_reuses_blends(matched, session_factory, test_settings):
    session = matched
    blends.enqueue_blend_generation(session, count=6, seed=1)
    run_jobs(session_factory, test_settings)
    first = [b.id for b in _blends(session)]
    blends.enqueue_blend_generation(session, count=6, seed=1)
    jobs = run_jobs(session_factory, test_settings)
    assert jobs[-1].result["created"] == 0 and jobs[-1].result["reused"] == 6
    assert [b.id for b in _blends(session)] == first


def test_chunked_generation_matches_the_plan(matched, session_factory, test_settings, monkeypatch):
    session = matched
    monkeypatch.setattr(blends, "CHUNK_ITEMS", 4)
    parent = blends.enqueue_blend_generation(session, count=10, seed=5, estimate=True)
    jobs = run_jobs(session_factory, test_settings)
    assert_succeeded(jobs)
    assert len([j for j in jobs if j.parent_id == parent.id]) == 3
    plan = blends.plan_generation(session, parent.payload)
    assert len(plan) == 10
    got = {(b.fragment_i_id, b.fragment_j_id, b.alpha) for b in _blends(session)}
    assert got == set(plan)
    estimates = session.scalar(
        sa.select(sa.func.count()).select_from(Label).where(
            Label.blend_id.is_not(None), Label.source == "estimate"
        )
    )
    assert estimates == len(plan)


def test_plan_comes_from_the_core_planner_with_the_fragments_lengths(matched):
    """The service plan is the core plan of the stored pairs and lengths, and a pair whose
    blends would be too short is planned only at alphas that give enough frames."""
    session = matched
    pairs = blends.candidate_pairs(session)
    lengths = blends.pair_lengths(session, pairs)
    frag = {f.id: f.n_frames for f in session.scalars(sa.select(Fragment))}
    assert lengths.tolist() == [[frag[i], frag[j]] for i, j in pairs]
    payload = {"strategy": "random", "count": 30, "alpha_min": -0.25, "alpha_max": 1.25,
               "seed": 7}
    expected = plan_blends(pairs, 30, -0.25, 1.25, seed=7, lengths=lengths).items()
    assert blends.plan_generation(session, payload) == expected

    # shorten one fragment so that extrapolating towards it gives a few frames only
    i, j = pairs[0]
    f = session.get(Fragment, j)
    f.end = f.start + 4
    session.flush()
    payload = dict(payload, pair=[i, j], alpha_min=0.5, alpha_max=1.25, count=20)
    plan = blends.plan_generation(session, payload)
    assert len(plan) == 20
    for _, _, a in plan:
        assert blend_length(frag[i], 4, a) >= MIN_BLEND_FRAMES
    unchecked = plan_blends([(i, j)], 20, 0.5, 1.25, seed=7)
    assert any(blend_length(frag[i], 4, a) < MIN_BLEND_FRAMES for _, _, a in unchecked.items())


def test_validation_writes_nothing(matched):
    session = matched
    with pytest.raises(InvalidInput, match="alpha_max"):
        blends.enqueue_blend_generation(session, count=3, alpha_max=1.3)
    with pytest.raises(InvalidInput, match="must not exceed"):
        blends.enqueue_blend_generation(session, count=3, alpha_min=0.8, alpha_max=0.2)
    with pytest.raises(NotFound):
        blends.enqueue_blend_generation(session, count=3, fragment_i=1, fragment_j=10**6)
    other = FragmentFactory()  # a take on the tiny factory skeleton
    demo = session.scalar(sa.select(Fragment.id).order_by(Fragment.id))
    with pytest.raises(Conflict, match="different skeletons"):
        blends.enqueue_blend_generation(session, count=3, fragment_i=demo, fragment_j=other.id)
    assert count(session, Job) == 1  # only the matching job


def test_no_matches_yet_is_a_conflict(session):
    seed_small(session, n_performers=2)
    with pytest.raises(Conflict, match="run content matching first"):
        blends.enqueue_blend_generation(session, count=3)


def test_named_fragments_pair_only_with_their_own_action(session, session_factory, test_settings):
    """Three actions and two content clusters: SSD clustering must merge two actions, but
    fragments named after an action are paired only with that action."""
    frags = {
        action: [FragmentFactory(take=TakeFactory(seed=100 + 2 * n + k), action=action)
                 for k in range(2)]
        for n, action in enumerate(("walk", "bow", "bye"))
    }
    matching.enqueue_matching(session, n_clusters=2)
    assert_succeeded(run_jobs(session_factory, test_settings, session))
    same = {tuple(sorted(f.id for f in pair)) for pair in frags.values()}
    assert set(blends.candidate_pairs(session)) == same
    clusters = {a: {f.cluster for f in fs} for a, fs in frags.items()}
    assert all(len(c) == 1 for c in clusters.values())
    assert len(set.union(*clusters.values())) == 3

    # a match stored across two actions (an earlier matching run) is no candidate either
    session.execute(sa.update(ContentMatch).values(matched=True))
    session.commit()
    assert set(blends.candidate_pairs(session)) == same
    blends.enqueue_blend_generation(session, count=12, seed=4)
    assert_succeeded(run_jobs(session_factory, test_settings))
    action = {f.id: f.action for f in session.scalars(sa.select(Fragment))}
    rows = _blends(session)
    assert rows and all(action[b.fragment_i_id] == action[b.fragment_j_id] for b in rows)
    bow, bye = frags["bow"][0].id, frags["bye"][0].id
    with pytest.raises(Conflict, match="different actions"):
        blends.enqueue_blend_generation(session, count=1, fragment_i=bow, fragment_j=bye)
