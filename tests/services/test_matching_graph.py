"""Content matching above the neighbour-graph threshold: the stored content matches are the
exact K-NN graph of the exhaustive matrix, clusters and blend pairs come from it."""

from __future__ import annotations

import numpy as np
import pytest
import sqlalchemy as sa

from app.motion import dtw
from app.services import blends, matching
from app.tables import ContentMatch, Fragment
from tests.ml_data import assert_succeeded, count, run_jobs, seed_small

K = 4


@pytest.fixture
def graph_settings(test_settings, monkeypatch):
    monkeypatch.setattr(matching, "NEIGHBOURS_K", K)
    return test_settings.model_copy(update={"matching_graph_above": 5})


def _exhaustive_edges(session) -> dict[tuple[int, int], float]:
    """The symmetrised K-NN graph read off the full SSD matrix (ties by index)."""
    frags = list(session.scalars(sa.select(Fragment).order_by(Fragment.id)))
    M = dtw.ssd_matrix(matching.matching_content(session, frags))
    np.fill_diagonal(M, np.inf)
    ids = [f.id for f in frags]
    edges = {}
    for r in range(len(ids)):
        for c in np.lexsort((np.arange(len(ids)), M[r]))[:K]:
            a, b = sorted((ids[r], ids[int(c)]))
            edges[(a, b)] = float(M[r, c])
    return edges


def _stored(session) -> dict[tuple[int, int], tuple[float, bool]]:
    session.rollback()
    session.expire_all()
    rows = session.execute(sa.select(ContentMatch.fragment_i_id, ContentMatch.fragment_j_id,
                                     ContentMatch.ssd, ContentMatch.matched))
    return {(i, j): (d, m) for i, j, d, m in rows}


def _check_graph(session, n_clusters_expected: int) -> dict[tuple[int, int], tuple[float, bool]]:
    stored = _stored(session)
    ref = _exhaustive_edges(session)
    assert stored.keys() == ref.keys()  # identical neighbours, O(N K) rows
    for key, d in ref.items():
        assert stored[key][0] == pytest.approx(d, rel=1e-9, abs=1e-12)
    frag = {f.id: f for f in session.scalars(sa.select(Fragment))}
    assert len({f.cluster for f in frag.values()}) == n_clusters_expected
    for (i, j), (_, m) in stored.items():
        assert m == (frag[i].cluster == frag[j].cluster)
    medoids = [f for f in frag.values() if f.is_medoid]
    assert sorted(m.cluster for m in medoids) == sorted({f.cluster for f in frag.values()})
    return stored


def test_graph_matching_stores_the_exact_neighbour_graph(session, session_factory,
                                                         graph_settings):
    seed_small(session)
    matching.enqueue_matching(session, n_clusters=5)
    jobs = run_jobs(session_factory, graph_settings, session)
    assert_succeeded(jobs)
    assert len(jobs[0].result["neighbour_graph"]) == 1
    stored = _check_graph(session, 5)
    n = count(session, Fragment)
    assert len(stored) <= n * K
    frag = {f.id: f for f in session.scalars(sa.select(Fragment))}
    clusters = {}
    for f in frag.values():
        clusters.setdefault(f.cluster, set()).add(f.action)
    assert all(len(a) == 1 for a in clusters.values())  # named: one action per cluster
    pairs = blends.candidate_pairs(session)
    assert pairs and all(p in stored for p in pairs)  # blend pairs are graph neighbours
    assert all(frag[i].action == frag[j].action for i, j in pairs)
    assert set(pairs) == {p for p, (_, m) in stored.items() if m}


def test_chunked_graph_equals_in_process_one(session, session_factory, graph_settings,
                                             monkeypatch):
    seed_small(session)
    matching.enqueue_matching(session, n_clusters=5)
    assert_succeeded(run_jobs(session_factory, graph_settings))
    direct = _stored(session)
    clusters = {f.id: f.cluster for f in session.scalars(sa.select(Fragment))}

    monkeypatch.setattr(matching, "SPLIT_ABOVE_FRAGMENTS", 5)
    monkeypatch.setattr(matching, "GRAPH_CHUNK_ROWS", 7)
    parent = matching.enqueue_matching(session, n_clusters=5)
    jobs = run_jobs(session_factory, graph_settings)
    assert_succeeded(jobs)
    children = [j for j in jobs if j.parent_id == parent.id]
    assert [tuple(j.result["rows"]) for j in children] == [(0, 7), (7, 14), (14, 20)]
    chunked = _stored(session)
    assert chunked.keys() == direct.keys()
    for key, (d, m) in direct.items():
        assert chunked[key][0] == pytest.approx(d, rel=1e-9, abs=1e-12)
        assert chunked[key][1] == m
    assert {f.id: f.cluster for f in session.scalars(sa.select(Fragment))} == clusters


def test_unnamed_fragments_are_clustered_on_the_graph(session, session_factory, graph_settings):
    seed_small(session)
    truth = {f.id: f.action for f in session.scalars(sa.select(Fragment))}
    session.execute(sa.update(Fragment).values(action=matching.UNNAMED_ACTION))
    session.commit()
    matching.enqueue_matching(session, n_clusters=5)
    assert_succeeded(run_jobs(session_factory, graph_settings, session))
    _check_graph(session, 5)
    frag = list(session.scalars(sa.select(Fragment)))
    by_cluster: dict[int, list[str]] = {}
    for f in frag:
        by_cluster.setdefault(f.cluster, []).append(truth[f.id])
    majority = sum(max(a.count(x) for x in set(a)) for a in by_cluster.values())
    assert majority / len(frag) >= 0.5, by_cluster


def test_small_corpus_keeps_all_pairs(session, session_factory, test_settings):
    seed_small(session)
    matching.enqueue_matching(session, n_clusters=5)
    jobs = run_jobs(session_factory, test_settings)
    assert_succeeded(jobs)
    assert jobs[0].result["neighbour_graph"] == []
    n = count(session, Fragment)
    assert count(session, ContentMatch) == n * (n - 1) // 2
