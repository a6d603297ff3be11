"""Content matching: SSD rows stored, clusters = actions, idempotent, chunked = unchunked."""

from __future__ import annotations

from collections import defaultdict

import pytest
import sqlalchemy as sa

from app.errors import Conflict
from app.services import matching
from app.tables import ContentMatch, Fragment, Job
from tests.factories import FragmentFactory, TakeFactory
from tests.ml_data import assert_succeeded, count, run_jobs, seed_small

N = 20  # 4 performers x 5 actions


def _clusters(session) -> dict[int, set[str]]:
    session.rollback()
    session.expire_all()
    out: dict[int, set[str]] = defaultdict(set)
    for f in session.scalars(sa.select(Fragment)):
        out[f.cluster].add(f.action)
    return dict(out)


def _ssd(session) -> dict[tuple[int, int], float]:
    session.rollback()
    session.expire_all()
    rows = session.execute(sa.select(ContentMatch.fragment_i_id, ContentMatch.fragment_j_id,
                                     ContentMatch.ssd))
    return {(i, j): d for i, j, d in rows}


def test_matching_clusters_fragments_by_action(session, session_factory, test_settings):
    seed_small(session)
    job = matching.enqueue_matching(session, n_clusters=5, created_by_id=None)
    assert job.status == "queued" and job.kind == "matching.run"
    jobs = run_jobs(session_factory, test_settings)
    assert_succeeded(jobs)
    assert jobs[0].result["n_clusters"] == 5 and jobs[0].result["n_fragments"] == N
    clusters = _clusters(session)
    assert sorted(len(a) for a in clusters.values()) == [1] * 5  # one action per cluster
    assert count(session, ContentMatch) == N * (N - 1) // 2
    matched = session.scalars(sa.select(ContentMatch).where(ContentMatch.matched.is_(True)))
    frag = {f.id: f for f in session.scalars(sa.select(Fragment))}
    pairs = list(matched)
    assert len(pairs) == 5 * (4 * 3 // 2)
    assert all(frag[p.fragment_i_id].cluster == frag[p.fragment_j_id].cluster for p in pairs)
    medoids = [f for f in frag.values() if f.is_medoid]
    assert len(medoids) == 5 and len({m.cluster for m in medoids}) == 5

    listed = matching.list_clusters(session)
    assert listed["total"] == 5
    for item in listed["items"]:
        assert len(item["fragment_ids"]) == 4 and sum(item["actions"].values()) == 4
        assert item["medoid_id"] in item["fragment_ids"]


def test_rerun_rewrites_instead_of_duplicating(session, session_factory, test_settings):
    seed_small(session)
    matching.enqueue_matching(session, n_clusters=5)
    run_jobs(session_factory, test_settings)
    first = _ssd(session)
    matching.enqueue_matching(session, n_clusters=5)
    assert_succeeded(run_jobs(session_factory, test_settings))
    assert _ssd(session) == pytest.approx(first)
    assert count(session, ContentMatch) == len(first)


def test_chunked_matrix_equals_in_process_one(
    session, session_factory, test_settings, monkeypatch
):
    seed_small(session)
    matching.enqueue_matching(session, n_clusters=5)
    run_jobs(session_factory, test_settings)
    direct, clusters = _ssd(session), _clusters(session)

    monkeypatch.setattr(matching, "SPLIT_ABOVE_FRAGMENTS", 5)
    monkeypatch.setattr(matching, "CHUNK_ROWS", 7)
    parent = matching.enqueue_matching(session, n_clusters=5)
    jobs = run_jobs(session_factory, test_settings)
    assert_succeeded(jobs)
    children = [j for j in jobs if j.parent_id == parent.id]
    assert [j.kind for j in children] == ["matching.ssd_rows"] * 3  # rows 0-7, 7-14, 14-20
    chunked = _ssd(session)
    assert chunked.keys() == direct.keys()
    for key, value in direct.items():
        assert chunked[key] == pytest.approx(value, rel=1e-6, abs=1e-9)
    assert _clusters(session) == clusters


def test_needs_two_fragments(session):
    with pytest.raises(Conflict, match="at least 2 fragments"):
        matching.enqueue_matching(session)
    assert count(session, Job) == 0


def test_idempotency_key_returns_the_same_job(session):
    seed_small(session, n_performers=1)
    a = matching.enqueue_matching(session, created_by_id=7, idempotency_key="k1")
    b = matching.enqueue_matching(session, created_by_id=7, idempotency_key="k1")
    c = matching.enqueue_matching(session, created_by_id=8, idempotency_key="k1")
    assert a.id == b.id != c.id


def test_row_blocks_balance_pairs_and_cover_every_row():
    from app.services.matching import row_blocks

    for n, k in [(250, 6), (151, 4), (10, 3), (2, 5), (1, 1)]:
        blocks = row_blocks(n, k)
        assert blocks[0][0] == 0 and blocks[-1][1] == n
        assert all(a[1] == b[0] for a, b in zip(blocks, blocks[1:], strict=False))
        assert len(blocks) <= max(1, min(k, n))
    pairs = [sum(250 - 1 - r for r in range(a, b)) for a, b in row_blocks(250, 6)]
    assert max(pairs) - min(pairs) <= 0.05 * sum(pairs) / len(pairs)


def test_only_unnamed_fragments_are_clustered(session, session_factory, test_settings):
    """Fragments imported without an action name are grouped by SSD, the others by name."""
    named = [FragmentFactory(take=TakeFactory(seed=200 + k), action=a)
             for k, a in enumerate(("bow", "bow", "bye"))]
    unnamed = [FragmentFactory(take=TakeFactory(seed=210 + k), action=matching.UNNAMED_ACTION)
               for k in range(3)]
    matching.enqueue_matching(session, n_clusters=1)
    jobs = run_jobs(session_factory, test_settings, session)
    assert_succeeded(jobs)
    assert jobs[0].result["n_clusters"] == 3  # bow, bye, one cluster of the unnamed
    assert len({f.cluster for f in unnamed}) == 1
    assert {f.cluster for f in named[:2]} != {f.cluster for f in unnamed}
    matched = {(m.fragment_i_id, m.fragment_j_id) for m in session.scalars(
        sa.select(ContentMatch).where(ContentMatch.matched.is_(True)))}
    ids = sorted(f.id for f in unnamed)
    assert matched == {tuple(sorted((named[0].id, named[1].id)))} | {
        (a, b) for a in ids for b in ids if a < b}
