"""The one blend planner (app.style.blend_plan) that the service and the dataset folder call."""

import numpy as np
import pytest

from app.motion.errors import ShapeError
from app.motion.interpolation import space_time_interpolate
from app.motion.time_warp import blend_length
from app.style.blend_plan import MIN_BLEND_FRAMES, pairs_within_groups, plan_blends

PAIRS = [(1, 2), (3, 4), (5, 6)]


def _first_draws(pairs, count, a0, a1, seed):
    """The plain draws: ``count`` pair indices, then ``count`` alphas, rounded to 1e-3."""
    rng = np.random.default_rng(seed)
    which = rng.integers(len(pairs), size=count)
    alphas = np.round(rng.uniform(a0, a1, size=count), 3)
    return [(*pairs[k], float(a)) for k, a in zip(which.tolist(), alphas.tolist(), strict=True)]


def test_plan_is_deterministic_and_in_range():
    a = plan_blends(PAIRS, 50, 0.0, 0.5, seed=9).items()
    assert a == plan_blends(PAIRS, 50, 0.0, 0.5, seed=9).items()
    assert a != plan_blends(PAIRS, 50, 0.0, 0.5, seed=10).items()
    alphas = np.array([x[2] for x in a])
    assert alphas.min() >= 0.0 and alphas.max() <= 0.5
    assert np.array_equal(alphas, np.round(alphas, 3))
    assert {(i, j) for i, j, _ in a} == set(PAIRS)
    assert len(a) == 50 and len(set(a)) == 50


def test_without_short_or_repeated_draws_the_plan_is_the_first_draws():
    lengths = [[120, 100]] * len(PAIRS)  # never short in [-0.25, 1.25]
    for seed in range(5):
        plan = plan_blends(PAIRS, 40, -0.25, 1.25, seed=seed, lengths=lengths)
        first = _first_draws(PAIRS, 40, -0.25, 1.25, seed)
        if len(set(first)) == 40:
            assert plan.items() == first
            assert plan.n_short == plan.n_repeated == 0


def test_short_draws_are_replaced_by_later_draws():
    """Pair (3, 4) extrapolated towards its 4-frame fragment gives blends of 2 to 7 frames:
    those draws give way to later ones; every other draw keeps its place."""
    lengths = [[60, 60], [40, 4], [60, 60]]
    plan = plan_blends(PAIRS, 60, 0.0, 1.25, seed=3, lengths=lengths)
    assert len(plan) == 60 and plan.n_short > 0
    L = {p: tuple(n) for p, n in zip(PAIRS, lengths, strict=True)}
    frames = [blend_length(*L[(i, j)], a) for i, j, a in plan.items()]
    assert min(frames) >= MIN_BLEND_FRAMES
    first = _first_draws(PAIRS, 60, 0.0, 1.25, 3)
    kept = [d for d in first if blend_length(*L[d[:2]], d[2]) >= MIN_BLEND_FRAMES]
    assert len(kept) == 60 - plan.n_short - plan.n_repeated
    assert plan.items()[: len(kept)] == kept
    # the same draws without lengths: some of them are the short blends
    unchecked = plan_blends(PAIRS, 60, 0.0, 1.25, seed=3)
    assert min(blend_length(*L[(i, j)], a) for i, j, a in unchecked.items()) < MIN_BLEND_FRAMES


def test_repeated_draws_are_replaced_and_a_plan_can_run_out():
    plan = plan_blends([(1, 2)], 5, 0.5, 0.503, seed=0)  # only 4 distinct alphas exist
    assert len(plan) == 4 and sorted(plan.alpha.tolist()) == [0.5, 0.501, 0.502, 0.503]
    assert plan.n_repeated > 0
    none = plan_blends([(1, 2)], 3, 1.0, 1.25, lengths=[[100, 5]], max_rounds=4)
    assert len(none) == 0 and none.n_short == 12  # 3 draws in each of 4 rounds
    assert len(plan_blends([], 3, 0.0, 1.0)) == 0


def test_ranked_proposals_follow_the_same_rules():
    """Strategy "active": the proposals in their order, a short or repeated one giving way
    to the next, asked for until there are enough or none are new."""
    calls = []
    ranked = [(1, 1.25), (0, 0.5), (0, 0.5), (2, 0.25), (1, 0.1), (0, 0.9)]

    def propose(n):
        calls.append(n)
        top = ranked[:n]
        return [k for k, _ in top], [a for _, a in top]

    lengths = [[50, 50], [40, 4], [50, 50]]
    plan = plan_blends(PAIRS, 3, -0.25, 1.25, lengths=lengths, propose=propose)
    assert plan.items() == [(1, 2, 0.5), (5, 6, 0.25), (3, 4, 0.1)]
    assert (plan.n_short, plan.n_repeated) == (1, 1)
    assert calls == [3, 5]
    plan = plan_blends(PAIRS, 10, -0.25, 1.25, lengths=lengths, propose=propose)
    assert len(plan) == 4 and calls[-2:] == [10, 12]  # the proposals ran out


def test_blend_length_is_the_length_of_the_blend():
    rng = np.random.default_rng(0)
    for _ in range(40):
        ti, tj = (int(v) for v in rng.integers(2, 60, size=2))
        alpha = float(rng.uniform(-0.25, 1.25))
        out = space_time_interpolate(rng.normal(size=(ti, 3)), rng.normal(size=(tj, 3)), alpha)
        assert out.shape[0] == blend_length(ti, tj, alpha)
    assert blend_length(np.array([10, 30]), np.array([30, 10]), 0.5).tolist() == [20, 20]


def test_pairs_within_groups_and_validation():
    assert pairs_within_groups([2, 2, 0, 2]).tolist() == [[0, 1], [0, 3], [1, 3]]
    assert pairs_within_groups([0, 1]).shape == (0, 2)
    with pytest.raises(ShapeError, match="count must be >= 1"):
        plan_blends(PAIRS, 0, 0.0, 1.0)
    with pytest.raises(ShapeError, match="alpha range"):
        plan_blends(PAIRS, 1, 1.0, 0.0)
    with pytest.raises(ShapeError, match="lengths must have the shape of pairs"):
        plan_blends(PAIRS, 1, 0.0, 1.0, lengths=[[10, 10]])
    with pytest.raises(ShapeError, match="proposed pair indices"):
        plan_blends(PAIRS, 1, 0.0, 1.0, propose=lambda n: ([7], [0.5]))
