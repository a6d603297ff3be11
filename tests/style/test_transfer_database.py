"""`database_from_table`: the one policy both transfer adapters (service, CLI) go through."""

from __future__ import annotations

import numpy as np
import pytest

from app.motion import bvh
from app.motion.errors import ShapeError
from app.style.transfer.database import FragmentTable, database_from_table
from tests.factories import tiny_bvh


def _table(actions, effort=None, **kw) -> FragmentTable:
    n = len(actions)
    motions = [bvh.parse(tiny_bvh(20, seed=k)) for k in range(n)]
    E = np.zeros((n, 3)) if effort is None else np.asarray(effort, float)
    C = np.arange(2 * n, dtype=float).reshape(n, 2)
    return FragmentTable(motions, E, C, [f"f{k}" for k in range(n)], actions=actions, **kw)


def test_unlabelled_fragments_are_left_out_with_their_rows():
    E = np.zeros((4, 3))
    E[1] = np.nan
    S = np.arange(16, dtype=float).reshape(4, 4)
    S = S + S.T
    np.fill_diagonal(S, 0)
    db = database_from_table(_table([None] * 4, E, neighbour_ssd=S, medoids=[1, 3]))
    assert db.ids == ["f0", "f2", "f3"]
    np.testing.assert_array_equal(db.coefficients[:, 0], [0, 4, 6])
    np.testing.assert_array_equal(db.neighbour_ssd, S[np.ix_([0, 2, 3], [0, 2, 3])])
    assert db.medoids == (2,) and db.contents == ()


def test_action_names_are_content_labels_only_when_every_fragment_has_one():
    named = database_from_table(_table(["bow", "bow", "bye", "bye"]))
    assert named.contents == ("bow", "bow", "bye", "bye") and named.metric is not None
    partly = database_from_table(_table(["bow", "bow", "bye", None]))
    assert partly.contents == () and partly.metric is None


def test_needs_two_labelled_fragments():
    with pytest.raises(ShapeError, match="at least 2 labelled"):
        database_from_table(_table([None] * 3, [[0, 0, 0], [np.nan] * 3, [np.nan] * 3]))


def test_candidate_count_is_the_fragments_own_content_within_bounds():
    from app.style.transfer.database import MAX_CANDIDATES, MIN_CANDIDATES

    db = database_from_table(_table(["walk"] * 3 + ["bow"] * 20 + ["bye"] * 8))
    counts = [db.candidate_count(i) for i in range(db.n_fragments)]
    assert counts == [MIN_CANDIDATES] * 3 + [MAX_CANDIDATES] * 20 + [8] * 8
    assert {db.contents[j] for j in db.neighbours(25, db.candidate_count(25))} == {"bye"}
    unnamed = database_from_table(_table([None] * 7))
    assert [unnamed.candidate_count(i) for i in range(7)] == [MIN_CANDIDATES] * 7
    assert database_from_table(_table([None] * 3)).candidate_count(0) == 3
